import sys, torch; torch.set_num_threads(1)
from torchnav.train import Trainer
from torchnav.policy import Rollout
from torchnav.env import make_world
from torchnav.train import pool_major
from torchnav.genes import joint
run, pidx = sys.argv[1], int(sys.argv[2])
tr = Trainer.resume(run, log=False)
world = make_world(pool_major(tr.train_domains[:1], len(tr.cfg.pools)), tr.cfg.env, "cpu", shape=tr.shape)
ro = Rollout(world, tr.pset, tr.pool, tr.cfg.learn.fusion)
R = ro.R
kg = tr.pool.keyed
print("keys", [(int(k), int(a), float(w), int(r)) for k, a, w, r, al in zip(kg.key[pidx], kg.action[pidx], kg.weight[pidx], kg.role[pidx], kg.alive[pidx]) if al][:40])
seen = {}
t = 0
while not bool(ro.state.done.all()) and t < 600:
    obs, c, actions, info = ro.decide()
    b = pidx * R
    code = int(ro.codes()[b])
    st = (tuple(ro.state.pos[b].tolist()), int(ro.state.heading[b]))
    fired = [(int(kg.action[pidx, g]), round(float(c[pidx, 0, tr.pool.shape[1] + g]), 3)) for g in range(kg.K) if kg.alive[pidx, g] and c[pidx, 0, tr.pool.shape[1] + g] > 0]
    if t > 200 or fired:
        print(t, st, "naive", int(obs.naive[b]), "act", int(actions[b]), "fired", fired, "scores", [round(float(x), 3) for x in info[pidx, 0]])
    if st in seen and t > 300: break
    seen[st] = t
    ro.advance(actions); t += 1
