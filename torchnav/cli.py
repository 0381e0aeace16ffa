"""The ``torchnav`` command line: ``naive``, ``prior``, ``maps``, ``render``, ``eval``, ``genes``, ``train``,
``tune``, ``sweep``, ``figures``. It parses arguments and prints; the work is the library's (``naive`` and ``eval``:
:func:`torchnav.evaluation.evaluate`; ``train`` and ``tune``: :func:`torchnav.learn.runs.open_run`).

Map arguments are files or folders, or, without them, the built-in office set (``--n``, ``--seed``).
``--config`` takes a run file shipped in the package by name (``paper``, the default of ``train``;
``tune``, the default of ``tune``; ...) or a path. Options may come before or after positional
arguments. Bad input exits with status 2 and one line naming the file, line or option, never a
traceback; a run folder is locked while ``train``, ``tune`` or ``sweep`` works in it; Ctrl-C in
``train`` or ``tune`` prints the command that continues the run. Long work shows a progress bar
(tqdm) on a terminal and one line per generation or round otherwise. Tested in ``tests/test_cli.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from torchnav.files import builtin_configs, check_out, config_file  # no torch: --help stays fast


# -------------------- shared arguments -----------------------------------------------------------
def _add_map_args(p: argparse.ArgumentParser) -> None:
    """MAPS and the world options; their defaults are None so that a run's own settings can refuse them."""
    p.add_argument("maps", nargs="*", help="map files (.map with .map.scen, .txt ASCII, .yaml ROS) or folders")
    p.add_argument("-r", "--recursive", action="store_true", help="also read maps in subfolders of folder arguments")
    p.add_argument("--n", type=int, default=None, help="number of generated office maps (default 20)")
    p.add_argument("--seed", type=int, default=None, help="office generator seed (default 0)")
    p.add_argument("--vision", choices=["paper", "disk"], default=None, help="vision rule (default paper)")
    p.add_argument("--radius", type=float, default=None, help="vision radius r (default 5)")
    p.add_argument("--cap-factor", type=float, default=None, help="step cap = factor * |p*|, >= 1 (default 10); a robot "
                   "not at the goal by then fails, and a failure counts as C = cap / |p*|, about the factor: tables "
                   "show it as 'failed' and the summary says how many failed")
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:N (default cpu; not meta)")


def _add_run_args(p: argparse.ArgumentParser, config_help: str, example: str, resume_help: str) -> None:
    """The options ``train`` and ``tune`` share: the run file, overrides, the run folder, resume/overwrite."""
    p.add_argument("--config", default=None, metavar="NAME|FILE", help=config_help)
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help=f"override a config value (repeatable), e.g. {example}")
    p.add_argument("--name", default=None, help="run name, a folder inside --runs (default: the config's name)")
    p.add_argument("--runs", default="runs", help="folder of runs (default runs/)")
    p.add_argument("--resume", action="store_true", help=resume_help)
    p.add_argument("--overwrite", action="store_true", help="replace an existing run")
    p.add_argument("--device", default=None, help="torch device (overrides the config)")
    p.set_defaults(func=cmd_run)


def _maps(args) -> tuple[int, object]:
    """``(count, Domains)``: the MAPS given, or the office set of ``--n`` and ``--seed`` (made lazily)."""
    from torchnav.errors import ConfigError

    if getattr(args, "maps", None):
        from torchnav.world.maps import load_many

        doms = load_many(args.maps, recursive=args.recursive)
        return len(doms), doms
    from torchnav.evaluation import office_maps

    n = 20 if args.n is None else args.n
    if n < 1:
        raise ConfigError("--n", f"must be >= 1, got {n}")
    return n, office_maps(n, args.seed or 0)


def _env_config(args):
    """The world settings the options give (``EnvConfig``'s defaults, the paper's, for the others)."""
    from torchnav.world.env import EnvConfig

    r = args.radius if args.radius is None or not float(args.radius).is_integer() else int(args.radius)
    return EnvConfig(**{k: v for k, v in {"radius": r, "vision": args.vision, "cap_factor": args.cap_factor}.items()
                        if v is not None})


def _bar(total: int | None, desc: str, unit: str):
    """A tqdm bar on stderr that fits the terminal; disabled when stderr is not a terminal."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True, leave=True, disable=None, file=sys.stderr)


def _check_device(device: str, field: str = "--device") -> None:
    """Refuse a device this machine lacks (``resolve_device``) or one that holds no data (``meta``)."""
    from torchnav.errors import ConfigError
    from torchnav.world.env import resolve_device

    if resolve_device(device, field).type not in ("cpu", "cuda", "mps", "xpu"):
        raise ConfigError(field, f"{device!r} holds no data, nothing can run on it (expected cpu, cuda or cuda:N)")


# -------------------- naive, maps, render --------------------------------------------------------
def _print_evals(args, evals, title, gap: bool) -> None:
    """``evaluate``'s ``evals`` as JSON (``--json``) or one table each (pi_0 beside others: the ``naive C`` column)."""
    from torchnav.evaluation import as_json
    from torchnav.world.metrics import format_table

    if args.json:
        print(json.dumps(as_json(evals), indent=2))
        return
    shown = [e for e in evals if e.kind != "naive"] or evals
    naive = next((e.domains for e in evals if e.kind == "naive" and e not in shown), None)
    for e in shown:
        print(format_table(e.domains, e.summary, title=title(e), naive=naive, cap_factor=e.env.cap_factor))
        if e.deviation_rate is not None and e.kind != "naive":
            print(f"deviating from pi_0: {100 * e.deviation_rate:.1f}% of the steps")
        if gap:
            print()


def cmd_naive(args) -> int:
    from torchnav.evaluation import evaluate

    config = _env_config(args)
    world = f"vision={config.vision}, r={config.radius:g}"
    if args.prior is not None:  # the run's own world: a world option that differs from it is refused (evaluate)
        given = any(getattr(args, k) is not None for k in ("vision", "radius", "cap_factor"))
        target, desc, config = Path(args.prior), "learned planner", config if given else None
        title = lambda e: (f"learned planner pi_L of {args.prior} (unknown cells cost {e.price}), "  # noqa: E731
                           f"vision={e.env.vision}, r={e.env.radius:g}")
    elif args.unknown_cost is not None and args.unknown_cost != 1:
        target = desc = "cautious"
        title = lambda e: f"cautious planner (unknown cells cost {args.unknown_cost:g}), {world}"  # noqa: E731
    else:
        target, desc, title = "naive", "naive", lambda e: f"naive planner pi_0, {world}"
    total, maps = _maps(args)  # (evaluate refuses --prior with --unknown-cost before it reads anything)
    with _bar(total, desc, "map") as bar:
        evals = evaluate(target, maps, env=config, unknown_cost=None if target == "naive" else args.unknown_cost,
                         planner=args.prior is not None, device=args.device, progress=bar.update)
    _print_evals(args, evals, title, gap=False)
    return 0


def cmd_prior(args) -> int:
    """A run's occupancy prior as a model on floors it never trained on, and per map its planner's own skill."""
    from torchnav.evaluation import evaluate_prior
    from torchnav.learn.prior_quality import format_report

    maps = list(_maps(args)[1]) if args.maps else None
    report = evaluate_prior(Path(args.run), maps, n=args.n, seed=args.seed, every=args.every, device=args.device)
    print(json.dumps(report, indent=2) if args.json else format_report(report, maps=not args.summary))
    return 0


def cmd_maps(args) -> int:
    from torchnav.world.maps import write_movingai

    out = check_out(args.out, "--out", folder=True)
    n, maps = _maps(args)
    out.mkdir(parents=True, exist_ok=True)
    with _bar(n, "maps", "map") as bar:
        for d in maps:
            write_movingai(d, out / f"{d.name}.map")
            bar.update(1)
    print(f"wrote {n} office maps (seed {args.seed or 0}) to {out}/ as .map + .map.scen")
    return 0


def cmd_render(args) -> int:
    from torchnav.errors import ConfigError
    from torchnav.report.render import png_name, save_naive_png

    check_out(png_name(args.out), "--out", folder=False)  # the file save_png writes, in a folder that exists
    domains = list(_maps(args)[1])
    if not 0 <= args.index < len(domains):
        raise ConfigError("--index", f"must be in 0..{len(domains) - 1}, got {args.index}")
    out = save_naive_png(domains[args.index], args.out, _env_config(args), args.device, shortest=args.shortest,
                         triangles=args.triangles, memory=args.memory)
    print(f"wrote {out}")
    return 0


# -------------------- eval and genes: a pool file, the built-in naive pool, or a run folder ------
def cmd_eval(args) -> int:
    """Evaluate a fixed pool (a pool file, ``naive``, a run folder or a checkpoint) next to pi_0."""
    from torchnav.errors import ConfigError
    from torchnav.evaluation import evaluate, is_run, naive_gene_pool

    of_run = args.pool != "naive" and is_run(args.pool)
    world = [f"--{k.replace('_', '-')}" for k in ("n", "seed", "vision", "radius", "cap_factor")
             if getattr(args, k) is not None]
    if of_run and world:
        raise ConfigError(world[0], "a run is evaluated with its own world settings and domains "
                          "(give map files to evaluate it elsewhere, or --heldout)")
    env = None if of_run else _env_config(args)
    maps = list(_maps(args)[1]) if args.maps or not of_run else None
    naive = args.pool == "naive"
    target, pset = naive_gene_pool(maps, args.predicates, env.radius, args.device) if naive else (Path(args.pool), None)
    with _bar(None, "eval", "map") as bar:
        evals = evaluate(target, maps, env=env, fusion=args.fusion, heldout=args.heldout, best=args.best,
                         predicates=pset if pset is not None else args.predicates, baseline=not naive,
                         name=args.pool, device=args.device, progress=bar.update)
    _print_evals(args, evals, lambda e: (
        f"pool {e.name}, fusion {e.fusion}" if e.kind == "pool" else
        f"the learned planner pi_L alone (unknown cells cost {e.price})" if e.kind == "planner" else
        f"pool {e.name} ({e.potential}), {'best frozen pool, after ' if e.best else ''}"
        f"{'generation' if e.kind == 'train' else 'rounds'} {e.generation}"), gap=True)
    return 0


def cmd_genes(args) -> int:
    """A run's, pool file's or the naive pool's genes as rules, heaviest first (a training run's with their ages)."""
    from torchnav.errors import ConfigError
    from torchnav.evaluation import pools_of
    from torchnav.policy.genes import describe

    pool, pset, names, run = pools_of(args.run)
    stats = None if run is None else run.gene_stats
    head = ("naive: the built-in pool of the 3 naive genes (pi_0)" if args.run == "naive" else f"{args.run}: pool file"
            if run is None else f"{args.run}: {run.kind} run, {'generation' if run.kind == 'train' else 'rounds'} "
            f"{run.generation}")
    if args.pool is not None and args.pool not in names:
        raise ConfigError("--pool", f"no pool {args.pool!r} (expected one of {names})")
    if args.top < 1:
        raise ConfigError("--top", f"must be >= 1, got {args.top}")
    print(head)
    for p, name in enumerate(names):
        if args.pool is not None and name != args.pool:
            continue
        live, active = int(pool.alive[p].sum()), int(pool.active[p].sum())
        print(f"\n{name}: {live} live genes, {active} active; the {min(args.top, live)} heaviest:")
        print(describe(pool, pset.names, k=args.top, p=p, terms=args.terms, age=None if stats is None else stats.age,
                       stats=stats))
    return 0


# -------------------- train, tune, figures -------------------------------------------------------
def _interrupted(args, run_dir: Path) -> int:
    """Ctrl-C in ``train``/``tune``: say what was kept and the exact command that continues."""
    import shlex

    from torchnav.learn.runs import RUN_CHECKPOINTS

    argv = [a for a in args.argv if a != "--overwrite"]
    kept = (run_dir / RUN_CHECKPOINTS[args.command]).exists()
    cmd = shlex.join(["torchnav", *argv, *([] if "--resume" in argv or not kept else ["--resume"])])
    what = f"every finished {'generation' if args.command == 'train' else 'round'} is in its checkpoint"
    print(f"torchnav: interrupted; {what if kept else 'nothing was finished yet'}; continue with: {cmd}", file=sys.stderr)
    return 130


def _costs_line(pools: dict) -> str:
    """Per pool: the learning episodes' mean C, then ``f`` the frozen pool's on the training domains (``<`` after
    it: worse than its best, so an ``elitist`` run sent it back to the best, of generation ``g`` or the initial
    pool, ``<start``) and ``h`` on the held-out domains when they were evaluated this generation."""
    parts = []
    for k, v in pools.items():
        frozen = f" f{v['frozen']['mean_cost']:.3f}" if "frozen" in v else ""
        if v.get("reverted"):
            g = v["best"]["generation"]
            frozen += " <start" if g < 0 else f" <g{g}"
        held = f" h{v['heldout']['mean_cost']:.3f}" if "heldout" in v else ""
        parts.append(f"{k} {v['mean_cost']:.3f}{frozen}{held}")
    return "  ".join(parts)


def _progress_line(command: str, m: dict) -> str:
    """The line a generation (``train``) or round (``tune``) prints where stderr is no terminal."""
    pools = m["pools"]
    if command == "tune":
        held = lambda v: f" heldout {v['heldout']['mean_cost']:.3f}" if "heldout" in v else ""  # noqa: E731
        return (f"round {m['round']:2d}  " + "  ".join(f"{k} C {v['mean_cost']:.3f}{held(v)} dev "
                f"{100 * v['deviation_rate']:.1f}%" for k, v in pools.items()) + f"  ({m['seconds']:.1f} s)")
    keys = " ".join(f"{k} {v['covering_genes']}" for k, v in pools.items() if "covering_genes" in v)
    devs = " ".join(f"{k} {100 * v['deviation_rate']:.1f}%" for k, v in pools.items())
    if "samples" in m:  # a rule that learns from samples (the accuracy rule)
        left = " ".join(f"{k} {100 * v['left_pi_L']:.1f}% (genes {v['live']}, error {v['accuracy']['error']:.2f})"
                        for k, v in pools.items())
        return (f"generation {m['generation']:3d}  C {_costs_line(pools)}  left pi_L {left}  "
                f"({m['samples']} samples, {m['seconds']:.0f} s)")
    return (f"generation {m['generation']:3d}  C {_costs_line(pools)}  deviations {devs}"
            + (f"  keys {keys}" if keys else "") + f"  ({m['robot_steps_per_s']:.0f} robot-steps/s)")


def cmd_run(args) -> int:
    """``train`` and ``tune``: the run in its locked folder, a progress bar, and off a terminal one line per
    generation (round); Ctrl-C says how to continue."""
    from torchnav.learn.gradient import Tuner
    from torchnav.learn.runs import open_run, run_config
    from torchnav.learn.train import Trainer

    train, learner = args.command == "train", Trainer if args.command == "train" else Tuner
    overrides = list(args.set or []) + ([f'device="{args.device}"'] if args.device else [])  # --device overrides
    cfg, run_dir = run_config(args.command, config_file(args.config, "paper" if train else "tune"), overrides, args.name,
                              args.runs, args.resume, args.overwrite)  # refusals before anything is written
    _check_device(cfg.device, "--device" if args.device else "device")
    with open_run(learner, cfg, run_dir, args.command, args.resume, args.overwrite) as lr:  # a second start is refused
        try:
            if train and not lr.prior_ready:  # the learned family's network first ([prior]; minutes on 2 cores)
                pc, t0 = cfg.prior, time.perf_counter()
                print(f"copying the trained prior of {pc.load} ..." if pc.load else
                      f"training the occupancy prior on {pc.domains.n} floors ({pc.epochs} epochs) ...", flush=True)
                lr.fit_prior()
                print(f"prior ready in {time.perf_counter() - t0:.0f} s (TensorBoard: prior/loss, prior/quality)", flush=True)
                if lr.prior_scores is not None:
                    print(f"  on {min(pc.monitor, len(lr.heldout_domains))} held-out floors: {lr.prior_scores.line()}",
                          flush=True)
            total, done = (cfg.generations, lr.generation) if train else (cfg.tune.rounds + 1, lr.round)
            with _bar(total, f"{args.command} {cfg.name}", "gen" if train else "round") as bar:
                bar.update(done)

                def report(m):
                    bar.set_postfix_str(("C " if train else "") + _costs_line(m["pools"]), refresh=False)
                    bar.update(1)
                    if bar.disable:
                        print(_progress_line(args.command, m), flush=True)

                (lr.train if train else lr.run)(callback=report)
        except KeyboardInterrupt:
            return _interrupted(args, run_dir)
    print(f"run {cfg.name}: {lr.generation} generations, checkpoint and TensorBoard events in {run_dir}/" if train else
          f"run {cfg.name}: best pools in {run_dir / 'pool.pt'} (torchnav eval {run_dir}), "
          f"TensorBoard events and history.json in {run_dir}/")
    return 0


def cmd_figures(args) -> int:
    from torchnav.errors import ConfigError
    from torchnav.learn.runs import load_run
    from torchnav.report.figures import draw_run_figures

    run = load_run(args.run)
    if run.kind != "train":
        raise ConfigError("run", f"{args.run} is a tuning run (torchnav tune): the figures need a training run's "
                          f"per-generation history (torchnav train); evaluate it with torchnav eval {args.run}")
    if args.pool is not None and args.pool not in run.pool_names:
        raise ConfigError("--pool", f"no pool {args.pool!r} (expected one of {run.pool_names})")
    if not run.history:
        raise ConfigError("run", f"{args.run} has no finished generation yet (nothing to draw)")
    out = check_out(args.out, "--out", folder=True)
    first = run.cfg.train_domains.load()[0]  # Figure 2's floor
    for f in draw_run_figures(run.history, first, run.cfg.env, run.shape, out, pool=args.pool):
        print(f"wrote {f}")
    return 0


def cmd_sweep(args) -> int:
    from torchnav.errors import ConfigError
    from torchnav.sweep.table import sweep_table, to_json

    if args.report is not None:
        for flag, val in (("--config", args.config), ("--resume", args.resume), ("--overwrite", args.overwrite),
                          ("--address", args.address), ("--cpus", args.cpus), ("--name", args.name)):
            if val not in (None, False):
                raise ConfigError(flag, "cannot be combined with --report (it prints a finished sweep's table)")
        from torchnav.sweep.runner import read_plan, sweep_records

        plan, records = read_plan(Path(args.report)), sweep_records(Path(args.report))
    else:
        from torchnav.sweep.runner import RESULTS, drive_sweep, plan_sweep
        from torchnav.sweep.spec import load_sweep

        spec = load_sweep(config_file(args.config, "sweep", kind="sweep"))
        plan, sweep_dir = plan_sweep(spec, args.name, args.runs, args.address, args.cpus, args.resume, args.overwrite)
        out = sys.stderr if args.json else sys.stdout  # with --json, stdout holds only the JSON
        try:
            records = drive_sweep(plan, sweep_dir, args.address, args.cpus, args.resume, args.overwrite,
                                  echo=lambda line: print(line, file=out, flush=True))
        except KeyboardInterrupt:
            import shlex

            argv = [a for a in args.argv if a != "--overwrite"]
            print("torchnav: interrupted; finished trials are kept; continue with: "
                  + shlex.join(["torchnav", *argv, *([] if "--resume" in argv else ["--resume"])]), file=sys.stderr)
            return 130
    table, text = sweep_table(plan, records)
    if args.json:  # stdout is one JSON object
        print(json.dumps(to_json(table, records, plan["name"]), indent=2))
    else:
        print(text)
        if args.report is None:
            print(f"table in {sweep_dir}/{RESULTS}.csv and {RESULTS}.json; again with: torchnav sweep --report {sweep_dir}")
    return 0 if all(r["status"] == "finished" for r in records) else 1


# -------------------- the parser -----------------------------------------------------------------
class _Version(argparse.Action):
    """``--version``: the installed distribution's version (read only when asked: start-up stays fast)."""

    def __init__(self, option_strings, dest, **kw):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        from importlib.metadata import PackageNotFoundError, version

        from torchnav import __version__

        try:
            v = version("torchnav")
        except PackageNotFoundError:
            v = f"{__version__} (not installed: run from a source tree)"
        print(f"torchnav {v}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="torchnav",
                                 description="Evolving LCS navigation policies in partially observable grids.")
    ap.add_argument("--version", action=_Version, help="print torchnav's version (from the package metadata) and exit")
    names = list(builtin_configs())
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("naive", help="evaluate the naive freespace planner pi_0")
    _add_map_args(p)
    p.add_argument("--unknown-cost", type=float, default=None, metavar="K", help="plan with unknown cells costing K (> 0) "
                   "instead of 1: the cautious planner, not pi_0 (replans every step, ~2 ms per robot-step)")
    p.add_argument("--prior", default=None, metavar="RUN", help="the learned planner pi_L of a run trained with a [prior] "
                   "table (e.g. runs/transfer): unknown cells priced by its network's predicted occupancy q, with the "
                   "run's lam, price and trust rules ([prior])")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=cmd_naive)

    p = sub.add_parser("prior", help="a run's occupancy prior measured as a model on unseen floors (Brier, skill, "
                       "AUC, calibration, by distance; per map its planner's own skill)")
    p.add_argument("run", help="a run folder or checkpoint.pt trained with a [prior] table (e.g. runs/transfer)")
    p.add_argument("maps", nargs="*", help="map files or folders (default: the run's held-out floors)")
    p.add_argument("-r", "--recursive", action="store_true", help="also read maps in subfolders of folder arguments")
    p.add_argument("--n", type=int, default=None, help="office floors instead of the held-out ones (seed: the run's "
                   "held-out seed unless --seed)")
    p.add_argument("--seed", type=int, default=None, help="office generator seed of those floors")
    p.add_argument("--every", type=int, default=20, help="a scored memory every N steps of pi_0 (default 20)")
    p.add_argument("--summary", action="store_true", help="without the per-map table")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.set_defaults(func=cmd_prior)

    p = sub.add_parser("maps", help="write the generated office maps as Moving AI .map + .map.scen")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--n", type=int, default=None, help="number of maps (default 20)")
    p.add_argument("--seed", type=int, default=None, help="generator seed (default 0)")
    p.set_defaults(func=cmd_maps)

    p = sub.add_parser("render", help="draw a domain with the naive path as a PNG (the paper's Figure 2)")
    _add_map_args(p)
    p.add_argument("--index", type=int, default=0, help="which domain of the set (default 0)")
    p.add_argument("--out", required=True, help="PNG file to write ('.png' is added if missing)")
    p.add_argument("--triangles", action="store_true", help="mark each step with a heading triangle")
    p.add_argument("--shortest", action="store_true", help="also draw a shortest path")
    p.add_argument("--memory", action="store_true", help="shade the cells the robot never saw")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("eval", help="evaluate a fixed gene pool (file, 'naive', run folder or checkpoint) next to pi_0")
    p.add_argument("pool", help="a pool file, 'naive' (the 3 naive genes), a run folder (train or tune) or a checkpoint.pt")
    _add_map_args(p)
    p.add_argument("--predicates", help="predicate preset for the built-in 'naive' pool (default paper; refused for a pool "
                   "file or a run)")
    p.add_argument("--fusion", choices=["max", "vote"], default=None, help="fusion rule (default: vote for pool files, "
                   "the run's own rule for runs); max is refused for pools with keyed covering genes learned under "
                   "vote (they would act exactly as pi_0)")
    p.add_argument("--heldout", action="store_true", help="for a run: evaluate on its held-out domains")
    p.add_argument("--best", action="store_true", help="for a training run: its best frozen pools (lowest frozen training "
                   "cost at an evaluation) instead of the last (refused for a pool file or 'naive')")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser("genes", help="print a run's (or pool file's) genes as readable rules")
    p.add_argument("run", help="a run folder (train or tune), a checkpoint.pt, a pool file or 'naive' (the 3 naive genes)")
    p.add_argument("--pool", default=None, help="only this pool of the run (default: every pool)")
    p.add_argument("--top", type=int, default=10, help="genes per pool, heaviest first (default 10)")
    p.add_argument("--terms", type=int, default=4, help="terms printed per condition (default 4)")
    p.set_defaults(func=cmd_genes)

    p = sub.add_parser("train", help="train gene pools (TensorBoard events and checkpoints in runs/NAME/)")
    _add_run_args(p, f"a built-in run file by name ({', '.join(names)}; default paper, the paper's experiment) or the "
                  "path of a TOML run file", "learn.beta=2", "continue an existing run")

    p = sub.add_parser("tune", help="tune alpha by gradient on the true-map regret (DAgger); pools in runs/NAME/pool.pt")
    _add_run_args(p, f"a built-in run file by name (default tune; also {', '.join(n for n in names if n != 'tune')}) "
                  "or the path of a TOML run file (its [tune] table)", "tune.lr=0.1",
                  "continue an existing run after its last finished round")

    sweeps = list(builtin_configs("sweep"))
    p = sub.add_parser("sweep", help="train a run file over settings and seeds on Ray Tune (the [sweep] extra); "
                       "a table over seeds")
    p.add_argument("--config", metavar="NAME|FILE",
                   help=f"a sweep file: a built-in one by name ({', '.join(sweeps)}; default sweep) or a path")
    p.add_argument("--name", default=None, help="sweep name, a folder inside --runs (default: the sweep file's name)")
    p.add_argument("--runs", default="runs", help="folder of runs (default runs/); each trial is runs/NAME/TRIAL/")
    p.add_argument("--address", metavar="ADDR",
                   help="an existing Ray cluster: auto, or ray://HOST:PORT (default: start a local Ray on this machine)")
    p.add_argument("--cpus", type=int, default=None, help="CPUs of the local Ray (default: all cores)")
    p.add_argument("--resume", action="store_true", help="finish an interrupted sweep: only the trials not finished run")
    p.add_argument("--overwrite", action="store_true", help="replace an existing sweep folder")
    p.add_argument("--report", default=None, metavar="RUN", help="print the table of a sweep folder (runs nothing)")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("figures", help="draw the paper's figures (PNG) from a finished run")
    p.add_argument("run", help="a run folder (runs/NAME) or its checkpoint.pt")
    p.add_argument("--out", required=True, help="output folder (files of the same names there are replaced)")
    p.add_argument("--pool", default=None, help="pool whose paths Figure 1 shows (default: the first)")
    p.set_defaults(func=cmd_figures)
    return ap


def parse_args(argv=None) -> argparse.Namespace:
    """Parse ``argv``; options may follow positional arguments (``naive A.map --json B.map``): the command
    picks its own subparser, which parses the rest intermixed (argparse's intermixed parsing has no subcommands)."""
    ap = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    if argv and argv[0] in sub.choices:
        args = sub.choices[argv[0]].parse_intermixed_args(argv[1:])
        args.command, args.argv = argv[0], argv
        return args
    return ap.parse_args(argv)  # help, version, or an unknown command: argparse's own message


def main(argv=None) -> int:
    args = parse_args(argv)
    from torchnav.errors import TorchnavError

    try:
        if getattr(args, "device", None) is not None and args.command not in ("train", "tune"):
            _check_device(args.device)  # train and tune check the config's device, which --device overrides
        return args.func(args)
    except TorchnavError as e:
        print(f"torchnav: error: {e}", file=sys.stderr)
        return 2
    except FileNotFoundError as e:
        print(f"torchnav: error: {e.filename or e}: no such file", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the output was piped into e.g. `head`, which stopped reading
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("torchnav: interrupted (checkpoints and pool files are written atomically)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
