import sys, torch; torch.set_num_threads(1)
from torchnav.train import Trainer, pool_major
from torchnav.policy import Rollout
from torchnav.env import make_world
run, pidx = sys.argv[1], int(sys.argv[2])
tr = Trainer.resume(run, log=False)
world = make_world(pool_major(tr.train_domains[:1], len(tr.cfg.pools)), tr.cfg.env, "cpu", shape=tr.shape)
ro = Rollout(world, tr.pset, tr.pool, tr.cfg.learn.fusion)
R = ro.R; G = tr.pool.shape[1]
kg = tr.pool.keyed
b = pidx * R
seen = {}; t = 0; log = []
while not bool(ro.state.done[b]):
    obs, c, actions, info = ro.decide()
    st = (tuple(ro.state.pos[b].tolist()), int(ro.state.heading[b]))
    fired = [g for g in range(kg.K) if kg.active[pidx, g] and c[pidx, 0, G + g] > 0]
    key = (st, int((ro.state.memory[b] != 0).sum()))
    log.append((t, st, int(obs.naive[b]), int(actions[b]), [(g, int(kg.action[pidx, g]), int(kg.hits[pidx, g]), int(kg.age[pidx, g]), round(float(kg.weight[pidx, g]), 3)) for g in fired]))
    if key in seen:
        t0 = seen[key]
        print("cycle from", t0, "to", t)
        for e in log[t0:]: print(e)
        break
    seen[key] = t
    ro.advance(actions); t += 1
print("steps", t, "gen", tr.generation, "M", tr.cfg.pools[pidx].delay(tr.generation - 1))
