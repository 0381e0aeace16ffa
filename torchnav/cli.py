"""The ``torchnav`` command line: ``naive``, ``maps``, ``render``, ``eval``, ``train``, ``figures``.

Every subcommand takes map files or folders, or, without them, the built-in office set
(``--n``, ``--seed``). Bad input exits with status 2 and a one-line message, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


def _setup_threads() -> None:
    # 2-thread torch under default OpenMP spends milliseconds per op on this kind of machine; the
    # heavy lifting is in numba kernels that run their own threads.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import torch

    torch.set_num_threads(1)


def _add_world_args(p: argparse.ArgumentParser, maps: bool = True) -> None:
    if maps:
        p.add_argument("maps", nargs="*", help="map files (.map with .map.scen, .txt ASCII, .yaml ROS) or folders")
    p.add_argument("--n", type=int, default=20, help="number of generated office maps (default 20)")
    p.add_argument("--seed", type=int, default=0, help="office generator seed (default 0)")
    p.add_argument("--vision", choices=["paper", "disk"], default="paper", help="vision rule (default paper)")
    p.add_argument("--radius", type=float, default=5, help="vision radius r (default 5)")
    p.add_argument("--cap-factor", type=float, default=10.0, help="step cap = factor * |p*| (default 10)")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")


def _domains(args):
    from torchnav.errors import ConfigError

    if getattr(args, "maps", None):
        from torchnav.io import load_many

        return load_many(args.maps)
    from torchnav.office import office

    if args.n < 1:
        raise ConfigError("--n", f"must be >= 1, got {args.n}")
    return office(n=args.n, seed=args.seed)


def _env_config(args):
    from torchnav.env import EnvConfig

    r = int(args.radius) if float(args.radius).is_integer() else args.radius
    return EnvConfig(radius=r, vision=args.vision, cap_factor=args.cap_factor)


def _run_naive(domains, config, device, record=False, chunk=128):
    """Roll out pi_0 (the fused engine) in chunks of domains with a progress bar.

    Returns ``(results, trajectory of the first chunk or None, world of the first chunk, state of it)``.
    """
    from torchnav.env import make_world
    from torchnav.metrics import domain_results
    from torchnav.planning import naive_rollout
    from torchnav.progress import Progress

    bar = Progress(len(domains), "naive")
    results, first = [], None
    for i in range(0, len(domains), chunk):
        world = make_world(domains[i : i + chunk], config, device)
        state, traj = naive_rollout(world, record=record)
        results += domain_results(world, state)
        if first is None:
            first = (world, state, traj)
        bar.update(len(results), force=True)
    bar.close()
    return results, first


def cmd_naive(args) -> int:
    from torchnav.metrics import format_table, summarize

    domains = _domains(args)
    if args.unknown_cost is not None and args.unknown_cost != 1:
        from torchnav.env import make_world
        from torchnav.metrics import domain_results
        from torchnav.planning import cautious_rollout

        world = make_world(domains, _env_config(args), args.device)
        state, _ = cautious_rollout(world, args.unknown_cost)
        results = domain_results(world, state)
        title = f"cautious planner (unknown cells cost {args.unknown_cost:g}), vision={args.vision}, r={args.radius:g}"
    else:
        results, _ = _run_naive(domains, _env_config(args), args.device)
        title = f"naive planner pi_0, vision={args.vision}, r={args.radius:g}"
    summary = summarize(results)
    if args.json:
        print(json.dumps({"domains": results, "summary": summary}, indent=2))
    else:
        print(format_table(results, summary, title=title))
    return 0


def cmd_maps(args) -> int:
    from torchnav.io import write_movingai
    from torchnav.office import office

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for d in office(n=args.n, seed=args.seed):
        write_movingai(d, out / f"{d.name}.map")
    print(f"wrote {args.n} office maps (seed {args.seed}) to {out}/ as .map + .map.scen")
    return 0


def cmd_render(args) -> int:
    from torchnav.errors import ConfigError
    from torchnav.planning import shortest_path
    from torchnav.render import save_domain_png

    domains = _domains(args)
    if not 0 <= args.index < len(domains):
        raise ConfigError("--index", f"must be in 0..{len(domains) - 1}, got {args.index}")
    d = domains[args.index]
    _, (world, state, traj) = _run_naive([d], _env_config(args), args.device, record=True)
    paths = [{"path": traj[:, 0].cpu().numpy(), "label": f"naive |p| = {int(state.steps[0])}", "color": "tab:red"}]
    if args.shortest:
        paths.append({"path": shortest_path(world, 0), "label": f"shortest |p*| = {int(world.pstar[0])}", "color": "tab:blue"})
    cost = float(state.steps[0]) / float(world.pstar[0])
    out = save_domain_png(
        args.out, d.occupied, d.start, d.goal, paths=paths, triangles=args.triangles,
        memory=state.memory[0].cpu().numpy() if args.memory else None,
        title=f"{d.name}: naive path, C = {cost:.2f}",
    )
    print(f"wrote {out}")
    return 0


def _print_results(results, summary, title):
    from torchnav.metrics import format_table

    print(format_table(results, summary, title=title))


def cmd_eval(args) -> int:
    """Evaluate a fixed pool: a pool file, the built-in ``naive``, a run folder or a checkpoint."""
    from torchnav.env import make_world
    from torchnav.genes import load_pool, naive_pool
    from torchnav.metrics import domain_results, summarize
    from torchnav.policy import rollout_pool
    from torchnav.predicates import predicate_set

    target = Path(args.pool)
    if args.pool != "naive" and (target.is_dir() or target.name.endswith("checkpoint.pt")):
        return _eval_run(args, target)
    fusion = args.fusion or "vote"
    domains = _domains(args)
    config = _env_config(args)
    world = make_world(domains, config, args.device)
    H, W = world.occupied.shape[1:]
    if args.pool == "naive":
        pset = predicate_set(args.predicates, H, W, radius=config.radius)
        pool = naive_pool(pset, device=args.device)
    else:
        pool = load_pool(target, device=args.device)
        spec = pool.spec
        pset = predicate_set(spec.get("preset") or args.predicates, int(spec["H"]), int(spec["W"]), radius=spec["radius"])
        pset.check_spec(spec, source=str(target))
        if (H, W) != (pset.H, pset.W):
            world = make_world(domains, config, args.device, shape=(pset.H, pset.W))
    P = pool.shape[0]
    if P > 1:
        from torchnav.train import pool_major

        world = make_world(pool_major(domains, P), config, args.device, shape=tuple(world.occupied.shape[1:]))
    state, _ = rollout_pool(world, pset, pool, fusion)
    res = domain_results(world, state)
    D = len(domains)
    pools = []
    for p in range(P):
        r = res[p * D : (p + 1) * D]
        pools.append({"name": f"{args.pool}[{p}]" if P > 1 else args.pool, "fusion": fusion, "summary": summarize(r), "domains": r})
    if args.json:
        out = {"domains": pools[0]["domains"], "summary": pools[0]["summary"]} if P == 1 else {"pools": pools}
        print(json.dumps(out, indent=2))
    else:
        for pl in pools:
            _print_results(pl["domains"], pl["summary"], f"pool {pl['name']}, fusion {fusion}")
    return 0


def _eval_run(args, target: Path) -> int:
    from torchnav.train import Trainer

    tr = Trainer.resume(target, log=False)
    if args.maps:
        from torchnav.io import load_many

        domains = load_many(args.maps)
    elif args.heldout:
        domains = tr.heldout_domains
    else:
        domains = tr.train_domains
    best = bool(getattr(args, "best", False))
    res = tr.evaluate(domains, fusion=args.fusion, best=best)
    pools = []
    for p, spec in enumerate(tr.cfg.pools):
        r = res[spec.name]
        gen = tr.best[p]["generation"] + 1 if best else tr.generation
        pools.append({"name": spec.name, "potential": spec.potential, "M0": spec.M0, "dM": spec.dM,
                      "fusion": args.fusion or tr.cfg.learn.fusion, "generation": gen,
                      "summary": r["summary"], "domains": r["domains"]})
    if args.json:
        print(json.dumps({"pools": pools}, indent=2))
    else:
        for pl in pools:
            _print_results(pl["domains"], pl["summary"], f"pool {pl['name']} ({pl['potential']}), generation {pl['generation']}")
    return 0


def _run_config(args):
    """``(config, run name)`` of ``train``/``tune``: the TOML file, ``--set`` and ``--device``
    overrides, and ``--name`` (default: the config's name)."""
    from dataclasses import replace

    from torchnav.config import load_config

    overrides = list(args.set or [])
    if args.device:
        overrides.append(f'device="{args.device}"')
    cfg = load_config(args.config, overrides)
    name = args.name or cfg.name
    return replace(cfg, name=name), name


def cmd_train(args) -> int:
    from torchnav.progress import Progress
    from torchnav.train import Trainer, prepare_run_dir

    cfg, name = _run_config(args)
    run_dir = prepare_run_dir(Path(args.runs) / name, args.resume, args.overwrite)
    if args.resume and (run_dir / "checkpoint.pt").exists():
        tr = Trainer.resume(run_dir, cfg)
    else:
        tr = Trainer(cfg, run_dir)
    bar = Progress(cfg.generations, f"train {name}")
    bar.update(tr.generation, force=True)

    def report(m):
        costs = "  ".join(f"{k} C {v['mean_cost']:.3f}" + (f" frozen {v['frozen']['mean_cost']:.3f}" if "frozen" in v else "")
                          + (f" held {v['heldout']['mean_cost']:.3f}" if "heldout" in v else "")
                          + (f" keys {v['covering_genes']}" if "covering_genes" in v else "")
                          + f" dev {100 * v['deviation_rate']:.1f}%" for k, v in m["pools"].items())
        bar.update(m["generation"] + 1, extra=costs, force=True)
        if not bar.enabled:
            print(f"generation {m['generation']:3d}  {costs}  ({m['robot_steps_per_s']:.0f} robot-steps/s)", flush=True)

    tr.train(callback=report)
    bar.close()
    print(f"run {name}: {tr.generation} generations, checkpoint and TensorBoard events in {run_dir}/")
    return 0


def cmd_tune(args) -> int:
    from torchnav.gradient import Tuner
    from torchnav.train import prepare_run_dir

    cfg, name = _run_config(args)
    run_dir = Path(args.runs) / name
    tuner = Tuner(cfg, run_dir)  # validates the config and loads the maps before anything is touched
    prepare_run_dir(run_dir, False, args.overwrite)

    def report(m):
        parts = []
        for k, v in m["pools"].items():
            held = f" heldout {v['heldout']['mean_cost']:.3f}" if "heldout" in v else ""
            parts.append(f"{k} C {v['mean_cost']:.3f}{held} dev {100 * v['deviation_rate']:.1f}%")
        print(f"round {m['round']:2d}  " + "  ".join(parts) + f"  ({m['seconds']:.1f} s)", flush=True)

    tuner.run(callback=report)
    print(f"run {name}: best pools in {run_dir / 'pool.pt'} (torchnav eval {run_dir / 'pool.pt'}), "
          f"TensorBoard events and history.json in {run_dir}/")
    return 0


def cmd_figures(args) -> int:
    from torchnav.figures import draw_run_figures

    for f in draw_run_figures(args.run, args.out, pool=args.pool):
        print(f"wrote {f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="torchnav", description="Evolving LCS navigation policies in partially observable grids.")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("naive", help="evaluate the naive freespace planner pi_0")
    _add_world_args(p)
    p.add_argument("--unknown-cost", type=float, default=None, metavar="K",
                   help="plan with unknown cells costing K (> 0) instead of 1: the cautious planner, not pi_0 "
                        "(replans every step, ~2 ms per robot-step)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=cmd_naive)

    p = sub.add_parser("maps", help="write the generated office maps as Moving AI .map + .map.scen")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--n", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_maps)

    p = sub.add_parser("render", help="draw a domain with the naive path as a PNG (the paper's Figure 2)")
    _add_world_args(p)
    p.add_argument("--index", type=int, default=0, help="which domain of the set (default 0)")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--triangles", action="store_true", help="mark each step with a heading triangle")
    p.add_argument("--shortest", action="store_true", help="also draw a shortest path")
    p.add_argument("--memory", action="store_true", help="shade the cells the robot never saw")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("eval", help="evaluate a fixed gene pool (file, 'naive', run folder or checkpoint)")
    p.add_argument("pool", help="a pool file, 'naive' (the 3 naive genes), a run folder or a checkpoint.pt")
    _add_world_args(p)
    p.add_argument("--fusion", choices=["max", "vote"], default=None,
                   help="fusion rule (default: vote for pool files, the run's own rule for runs)")
    p.add_argument("--predicates", default="paper", help="predicate preset for the built-in 'naive' pool")
    p.add_argument("--heldout", action="store_true", help="for a run: evaluate on its held-out domains")
    p.add_argument("--best", action="store_true", help="for a run: its best frozen pools (lowest frozen training cost at an evaluation) instead of the last")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser("train", help="train gene pools (TensorBoard events and checkpoints in runs/NAME/)")
    p.add_argument("--config", required=True, help="TOML run file, e.g. configs/paper.toml")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config value (repeatable), e.g. learn.beta=2")
    p.add_argument("--name", default=None, help="run name (default: the config's name)")
    p.add_argument("--runs", default="runs", help="folder of runs (default runs/)")
    p.add_argument("--resume", action="store_true", help="continue an existing run")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run")
    p.add_argument("--device", default=None, help="torch device (overrides the config)")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("tune", help="tune alpha by gradient on the true-map regret (DAgger); pools in runs/NAME/pool.pt")
    p.add_argument("--config", required=True, help="TOML run file (its [tune] table), e.g. configs/tune.toml")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config value (repeatable), e.g. tune.lr=0.1")
    p.add_argument("--name", default=None, help="run name (default: the config's name)")
    p.add_argument("--runs", default="runs", help="folder of runs (default runs/)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run")
    p.add_argument("--device", default=None, help="torch device (overrides the config)")
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser("figures", help="draw the paper's figures (PNG) from a finished run")
    p.add_argument("run", help="a run folder (runs/NAME) or its checkpoint.pt")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--pool", default=None, help="pool whose paths Figure 1 shows (default: the first)")
    p.set_defaults(func=cmd_figures)
    return ap


def main(argv=None) -> int:
    from torchnav.errors import TorchnavError

    args = build_parser().parse_args(argv)
    _setup_threads()
    try:
        return args.func(args)
    except TorchnavError as e:
        print(f"torchnav: error: {e}", file=sys.stderr)
        return 2
    except FileNotFoundError as e:
        print(f"torchnav: error: {e.filename or e}: no such file", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
