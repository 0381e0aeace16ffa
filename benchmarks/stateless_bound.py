"""How much can any stateless policy over a set of predicates gain on pi_0? A greedy lookup-table bound.

A gene pool's action is a function of the predicate vector ``b`` only (pi_1 and pi_2 are stateless).
The most expressive such function is a lookup table over the values of ``b``. This script

1. rolls out pi_0 on the training maps and keys every visited state by its (discretised) predicate
   values of the chosen families (``distance`` in ``--bins`` bins, every other predicate rounded to
   0.001, which is exact for every discrete family, plus the heading);
2. sums, per key, the true-map regret of each action (:func:`torchnav.learn.gradient.action_regret`);
3. takes the keys where another action beats pi_0's by more than half a step, best first, and
   greedily keeps each exception (act as the table says on that key, pi_0 elsewhere) only if the
   training cost falls with every robot still succeeding (re-running only the maps whose current
   episode visits that key: on the others the policy, and so the episode, is unchanged);

and prints the final table's cost on the training and the held-out maps as JSON. The gain it finds is
a lower bound on what a stateless policy over these predicates can gain (the greedy search is not
exhaustive), and an upper bound on nothing; its point is the size: compare it with the paper's
1.8 -> 1.4-1.5.

    python benchmarks/stateless_bound.py                 # the heuristic families (and the heading), ~3 min
    python benchmarks/stateless_bound.py --families naive,heading,position --predicates paper
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import torch  # noqa: E402

from torchnav.world.env import EnvConfig, episode_cost, make_world  # noqa: E402
from torchnav.policy.genes import naive_pool  # noqa: E402
from torchnav.learn.gradient import action_regret, partial_predicates  # noqa: E402
from torchnav.world.office import office  # noqa: E402
from torchnav.policy.rollout import Rollout  # noqa: E402
from torchnav.policy.predicates import predicate_set  # noqa: E402


def keys_of(b: torch.Tensor, heading: torch.Tensor, names: list[str], bins: int) -> list[tuple]:
    """One hashable key per row of ``b [B, k]`` (with ``heading [B]``)."""
    cols = []
    for i, nm in enumerate(names):
        v = b[:, i]
        if nm == "distance":
            v = torch.floor((v + 1) / 2 * bins).clamp(max=bins - 1)
        else:
            v = torch.round(v * 1000)  # exact for every discrete family; position to 0.001
        cols.append(v.long())
    cols.append(heading.long())
    return [tuple(r) for r in torch.stack(cols, 1).tolist()]


def run(domains, pset, families, names, bins, table, collect=None, env=EnvConfig()):
    """pi_0 with the table's exceptions on every domain (one batch).

    Returns per domain ``(costs [D], successes [D], visited key sets [D], deviating steps [D],
    steps [D])``; ``collect`` (a dict) accumulates, per key, the summed regret of each action.
    """
    world = make_world(domains, env)
    ro = Rollout(world, pset, naive_pool(pset))
    D = len(domains)
    visited = [set() for _ in range(D)]
    dev = [0] * D
    while not bool(ro.state.done.all()):
        obs = ro.observation()
        keys = keys_of(partial_predicates(pset, obs, families), obs.heading, names, bins)
        act = obs.naive.clone()
        live = (~ro.state.done).tolist()
        reg = action_regret(world, ro.state.pos, ro.state.heading).tolist() if collect is not None else None
        for i, k in enumerate(keys):
            if not live[i]:
                continue
            visited[i].add(k)
            if k in table:
                act[i] = table[k]
            if collect is not None:
                e = collect.setdefault(k, [0.0, 0.0, 0.0, int(obs.naive[i])])
                for a in range(3):
                    e[a] += reg[i][a]
            dev[i] += int(act[i] != obs.naive[i])
        ro.advance(act)
    costs = episode_cost(world, ro.state).tolist()
    return costs, ro.state.success.tolist(), visited, dev, ro.state.steps.tolist()


def summary(res) -> dict:
    costs, succ, _, dev, steps = res
    return {"mean_cost": sum(costs) / len(costs), "success": sum(succ) / len(succ),
            "deviation_rate": sum(dev) / max(1, sum(steps))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--predicates", default="heuristic")
    ap.add_argument("--families", default="distance,naive,predictive,deadend,obstacle")
    ap.add_argument("--bins", type=int, default=4, help="bins of the distance predicate")
    ap.add_argument("--candidates", type=int, default=200, help="exceptions to try, best first")
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--heldout-seed", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    train, held = office(n=args.n, seed=args.seed), office(n=args.n, seed=args.heldout_seed)
    pset = predicate_set(args.predicates, 100, 100, radius=5)
    families = tuple(args.families.split(","))
    names = [nm for key, fam in pset.families.items() if key in families for nm in fam.names]
    data: dict = {}
    costs, succ, visited, dev, steps = run(train, pset, families, names, args.bins, {}, collect=data)
    base = sum(costs) / len(costs)
    cands = []
    for k, (r0, r1, r2, nv) in data.items():
        rs = [r0, r1, r2]
        best = min(rs)
        if rs[nv] - best > 0.5:
            cands.append((rs[nv] - best, k, rs.index(best)))
    cands.sort(reverse=True)
    # Greedy, evaluated exactly but only where it matters: the policy is deterministic and differs from
    # the current one only on key k, so a domain whose current episode never visits k is unchanged.
    table, tried = {}, 0
    for _, k, a in cands[: args.candidates]:
        hit = [i for i in range(len(train)) if k in visited[i]]
        if not hit:
            continue
        tried += 1
        table[k] = a
        c2, s2, v2, d2, n2 = run([train[i] for i in hit], pset, families, names, args.bins, table)
        if sum(c2) < sum(costs[i] for i in hit) - 1e-9 and all(s2):
            for j, i in enumerate(hit):
                costs[i], succ[i], visited[i], dev[i], steps[i] = c2[j], s2[j], v2[j], d2[j], n2[j]
        else:
            del table[k]
    tr = summary((costs, succ, visited, dev, steps))
    he = summary(run(held, pset, families, names, args.bins, table))
    he0 = summary(run(held, pset, families, names, args.bins, {}))
    print(json.dumps({
        "predicates": args.predicates, "families": list(families), "bins": args.bins,
        "keys_visited": len(data), "candidates": len(cands), "tried": tried,
        "exceptions_kept": len(table),
        "naive": {"train_mean_cost": base, "heldout_mean_cost": he0["mean_cost"]},
        "table": {"train_mean_cost": tr["mean_cost"], "train_success": tr["success"],
                  "train_deviation_rate": tr["deviation_rate"], "heldout_mean_cost": he["mean_cost"],
                  "heldout_success": he["success"], "heldout_deviation_rate": he["deviation_rate"]},
        "seconds": round(time.perf_counter() - t0, 1),
    }, indent=2))


if __name__ == "__main__":
    main()
