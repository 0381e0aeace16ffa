"""How much one deviation from the learned planner can buy: at states of pi_L's own episodes, the
episode forked with each of the three actions and then driven by pi_L on (the forked continuation of
docs/model.md, 4b; :func:`torchnav.policy.planner.prior_rollout` with ``forced``). Prints JSON.

    python benchmarks/fork_headroom.py --model runs/transfer --floors 20 --seed 2 --every 20

For each sampled state (every ``--every`` steps of each episode, the start included) the branch that
takes pi_L's own action is the episode itself (checked); a state's *regret* is the episode's length minus
the shortest branch's. A rule set that knew these payoffs and deviated once would save the regret of that
one state; the records say how often and how much there is to save, and by which action.

``--improve`` also drives each floor by the forks themselves: every ``--every`` steps the robot takes the
action whose branch arrives soonest (ties to pi_L's), then pi_L until the next choice. It reads the true
floor, so it is no policy: it bounds what rules predicting this payoff perfectly, choosing that often,
could reach (``improved``: mean C, beside pi_L's and pi_0's on the same floors).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import torch

from torchnav.files import config_file
from torchnav.learn.config import load_config
from torchnav.learn.runs import load_run
from torchnav.policy.planner import prior_rollout, recorded_actions
from torchnav.world.env import make_world
from torchnav.world.office import office


def forks(doms, env, fam, kw, prefixes, t, record=False):
    """Each floor ``doms[i]`` of ``prefixes`` (``{i: its episode's actions [>= t]}``) forked at step ``t``
    with each action, then driven on by pi_L: ``(cost [n, 3], actions [n, 3, T] or None)`` in the order of
    ``prefixes``; ``cost`` the branch's steps, 10**9 where it failed."""
    idx = list(prefixes)
    forced = torch.stack([torch.cat([prefixes[i][:t], torch.tensor([a])]) for i in idx for a in range(3)])
    state, traj = prior_rollout(make_world([doms[i] for i in idx for _ in range(3)], env), fam.model,
                                forced=forced, record=record, **kw)
    cost = torch.where(state.success, state.steps, torch.full_like(state.steps, 10**9)).reshape(len(idx), 3)
    acts = recorded_actions(traj, state.steps).reshape(len(idx), 3, -1) if record else None
    return cost, acts


def improve(doms, env, fam, kw, acts, steps, every) -> dict:
    """Drive every floor by its forks (see the module doc): ``{"pi_L", "improved", "pi_0", "choices",
    "deviations"}``, C means over the floors, and how many choices were made and how many left pi_L."""
    from torchnav.world.metrics import domain_results
    from torchnav.world.planning import naive_rollout

    B = len(doms)
    world = make_world(doms, env)
    pstar = world.pstar.to(torch.float64)
    cont = [acts[i, : int(steps[i])] for i in range(B)]  # each floor's best episode so far: its actions
    choices = deviations = 0
    t = 0
    while True:
        idx = [i for i in range(B) if len(cont[i]) > t]
        if not idx:
            break
        cost, bacts = forks(doms, env, fam, kw, {i: cont[i] for i in idx}, t, record=True)
        for j, i in enumerate(idx):
            own = int(cont[i][t])  # what the episode so far (pi_L from the last choice on) does here
            best = own if int(cost[j, own]) == int(cost[j].min()) else int(cost[j].argmin())
            choices += 1
            deviations += best != own
            cont[i] = bacts[j, best, : int(cost[j, best])]
        t += every
    length = torch.tensor([len(c) for c in cont], dtype=torch.float64)
    naive = [r["cost"] for r in domain_results(world, naive_rollout(world)[0])]
    return {"pi_L": float((steps / pstar).mean()), "improved": float((length / pstar).mean()),
            "pi_0": sum(naive) / B, "choices": choices, "deviations": deviations}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True, metavar="RUN", help="a run trained with a [prior] table")
    ap.add_argument("--floors", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2, help="office seed (not the held-out floors' 1 by default)")
    ap.add_argument("--size", type=int, default=100)
    ap.add_argument("--every", type=int, default=20, help="fork every N steps of each episode")
    ap.add_argument("--improve", action="store_true", help="also drive every floor by its forks (see above)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.every < 1 or args.floors < 1:
        sys.exit("fork_headroom.py: --every and --floors must be >= 1")
    run = load_run(args.model)
    env = run.cfg.env
    fam = run.predicate_set().family("prior")
    if fam is None:
        sys.exit(f"fork_headroom.py: {args.model} has no learned prior")
    kw = fam.planner_settings
    doms = office(args.floors, seed=args.seed, height=args.size, width=args.size)
    t0 = time.perf_counter()
    world = make_world(doms, env)
    state, traj = prior_rollout(world, fam.model, record=True, **kw)
    steps = state.steps.clone()
    acts = recorded_actions(traj, steps)  # [B, T]
    regrets, best_actions = [], []
    for t in range(0, int(steps.max()), args.every):
        idx = (steps > t).nonzero()[:, 0].tolist()
        if not idx:
            break
        cost, _ = forks(doms, env, fam, kw, {i: acts[i] for i in idx}, t)
        for j, i in enumerate(idx):
            a = int(acts[i, t])
            if int(cost[j, a]) != int(steps[i]):
                sys.exit(f"fork_headroom.py: the branch of {doms[i].name} at step {t} that takes pi_L's own action "
                         f"took {int(cost[j, a])} steps, the episode {int(steps[i])}")
            regrets.append(int(steps[i]) - int(cost[j].min()))
            best_actions.append(int(cost[j].argmin()))
    n = len(regrets)
    better = [r for r in regrets if r > 0]
    out = {"model": args.model, "floors": args.floors, "seed": args.seed, "every": args.every, "states": n,
           "pi_L_steps": int(steps.sum()), "share_better": len(better) / n, "mean_regret": sum(regrets) / n,
           "mean_gain_where_better": sum(better) / max(1, len(better)),
           "largest_gain": max(regrets), "better_by_action": {name: sum(1 for r, b in zip(regrets, best_actions)
                                                                         if r > 0 and b == k)
                                                               for k, name in enumerate(("forward", "left", "right"))},
           "seconds": round(time.perf_counter() - t0, 1)}
    if args.improve:
        out["improved"] = improve(doms, env, fam, kw, acts, steps, args.every)
        out["seconds"] = round(time.perf_counter() - t0, 1)
    text = json.dumps(out, indent=1)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
