import sys, time, torch
torch.set_num_threads(1)
sys.path.insert(0, sys.argv[1])
import torchnav
from torchnav.config import load_config
from torchnav.train import Trainer
print(torchnav.__file__)
cfg = load_config(sys.argv[2], ["generations=3", "paths_every=0", "eval_every=0", "frozen_every=0"] if "frozen" in open(sys.argv[1] + "/torchnav/config.py").read() else ["generations=3", "paths_every=0", "eval_every=0"])
tr = Trainer(cfg, None, log=False)
t = time.time(); tr.train(); print("3 gens", round(time.time() - t, 1), [round(m["seconds"], 1) for m in tr.history])
