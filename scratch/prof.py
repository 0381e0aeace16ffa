import time, torch, sys; torch.set_num_threads(1)
from torchnav.config import load_config
from torchnav.train import Trainer
cfg = load_config(sys.argv[1], sys.argv[2:])
tr = Trainer(cfg, None, log=False)
import torchnav.train as T
orig_le = T.learning_episode; orig_ev = tr.evaluate
tm = {"le": 0, "ev": 0}
def le(*a, **k):
    t = time.perf_counter(); r = orig_le(*a, **k); tm["le"] += time.perf_counter() - t; return r
def ev(*a, **k):
    t = time.perf_counter(); r = orig_ev(*a, **k); tm["ev"] += time.perf_counter() - t; return r
T.learning_episode = le; tr.evaluate = ev
t0 = time.perf_counter()
for m in tr.train():
    pass
print({k: round(v, 1) for k, v in tm.items()}, "total", round(time.perf_counter() - t0, 1))
for name, v in tr.history[-1]["pools"].items():
    print(name, "C", round(v["mean_cost"], 3), "frozen", round(v.get("frozen", {}).get("mean_cost", -1), 3), "held", round(v.get("heldout", {}).get("mean_cost", -1), 3), "best", v.get("best"), "keys", v.get("covering_genes"))
