"""The ``torchnav`` command line: ``naive``, ``maps``, ``render``, ``eval``, ``genes``, ``train``,
``tune``, ``sweep``, ``figures``.

Map arguments are files or folders, or, without them, the built-in office set (``--n``, ``--seed``).
``--config`` takes a run file shipped in the package by name (``paper``, the default of ``train``;
``tune``, the default of ``tune``; ...) or a path. Options may come before or after positional
arguments. Bad input exits with status 2 and one line naming the file, line or option, never a
traceback; Ctrl-C in ``train`` or ``tune`` prints the command that continues the run. Long work shows a progress bar (tqdm) on a
terminal and one line per generation or round otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from torchnav.files import builtin_configs  # no torch: --help stays fast

CHUNK = 128  # domains per naive batch: bounded memory, and progress for long sets

WORLD_DEFAULTS = {"n": 20, "seed": 0, "vision": "paper", "radius": 5.0, "cap_factor": 10.0}


# --------------------------------------------------------------------------------------------------
# shared arguments
# --------------------------------------------------------------------------------------------------
def _add_maps(p: argparse.ArgumentParser) -> None:
    p.add_argument("maps", nargs="*", help="map files (.map with .map.scen, .txt ASCII, .yaml ROS) or folders")
    p.add_argument("-r", "--recursive", action="store_true", help="also read maps in subfolders of folder arguments")


def _add_world_args(p: argparse.ArgumentParser) -> None:
    """The world options; their defaults are None so that a run's own settings can refuse them."""
    p.add_argument("--n", type=int, default=None, help="number of generated office maps (default 20)")
    p.add_argument("--seed", type=int, default=None, help="office generator seed (default 0)")
    p.add_argument("--vision", choices=["paper", "disk"], default=None, help="vision rule (default paper)")
    p.add_argument("--radius", type=float, default=None, help="vision radius r (default 5)")
    p.add_argument("--cap-factor", type=float, default=None,
                   help="step cap = factor * |p*|, >= 1 (default 10); a robot not at the goal by then fails, and a "
                        "failure counts as C = cap / |p*|, about the factor: tables show it as 'failed' and the "
                        "summary says how many failed")
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:N (default cpu; not meta)")


def _world(args, name: str):
    return getattr(args, name) if getattr(args, name) is not None else WORLD_DEFAULTS[name]


def _check_n(args):
    from torchnav.errors import ConfigError

    n = _world(args, "n")
    if n < 1:
        raise ConfigError("--n", f"must be >= 1, got {n}")
    return n


def _domain_chunks(args):
    """``(total, iterator of domain lists)``: the MAPS given, or the office set generated chunk by chunk."""
    if args.maps:
        from torchnav.world.maps import load_many

        doms = load_many(args.maps, recursive=args.recursive)
        return len(doms), (doms[i : i + CHUNK] for i in range(0, len(doms), CHUNK))
    from torchnav.world.office import office

    n, seed = _check_n(args), _world(args, "seed")
    return n, (office(n=min(CHUNK, n - i), seed=seed, start=i) for i in range(0, n, CHUNK))


def _domains(args) -> list:
    return [d for chunk in _domain_chunks(args)[1] for d in chunk]


def _env_config(args):
    from torchnav.world.env import EnvConfig

    r = _world(args, "radius")
    r = int(r) if float(r).is_integer() else r
    return EnvConfig(radius=r, vision=_world(args, "vision"), cap_factor=_world(args, "cap_factor"))


def _bar(total: int, desc: str, unit: str):
    """A tqdm bar on stderr that fits the terminal; disabled (None) when stderr is not a terminal."""
    from tqdm.auto import tqdm

    bar = tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True, leave=True, disable=None, file=sys.stderr)
    return bar


def _check_device(device: str, field: str = "--device") -> None:
    """Refuse a device this machine lacks (``resolve_device``) or one that holds no data (``meta``)."""
    from torchnav.errors import ConfigError
    from torchnav.world.env import resolve_device

    if resolve_device(device, field).type not in ("cpu", "cuda", "mps", "xpu"):
        raise ConfigError(field, f"{device!r} holds no data, nothing can run on it (expected cpu, cuda or cuda:N)")


def _check_out(path, field: str, folder: bool) -> Path:
    """Refuse an output path that cannot be written, before any work is done: a folder (``folder``) that
    exists as a file, a file name that is a folder, or a path under a file (``/dev/null/x``) or under a
    folder this user cannot write."""
    from torchnav.errors import ConfigError

    path = Path(path)
    if folder and path.exists() and not path.is_dir():
        raise ConfigError(field, f"{path} exists and is not a folder (expected a folder to write into)")
    if not folder and path.is_dir():
        raise ConfigError(field, f"{path} is a folder (expected a file name)")
    above = path if folder else path.parent
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise ConfigError(field, f"cannot write {path}: {above} is not a folder")
    if not os.access(above, os.W_OK):
        raise ConfigError(field, f"cannot write {path}: {above} is not writable")
    return path


# --------------------------------------------------------------------------------------------------
# naive, maps, render
# --------------------------------------------------------------------------------------------------
def _naive_results(chunks, total, config, device, desc="naive"):
    """pi_0 (the fused engine) over the domain chunks, with a progress bar; returns the result rows."""
    from torchnav.world.env import make_world
    from torchnav.world.metrics import domain_results
    from torchnav.world.planning import naive_rollout

    results = []
    with _bar(total, desc, "map") as bar:
        for doms in chunks:
            world = make_world(doms, config, device)
            state, _ = naive_rollout(world)
            results += domain_results(world, state)
            bar.update(len(doms))
    return results


def _planner_results(chunks, total, config, device, family):
    """The learned planner ``pi_L`` of ``family`` (a predicate set's ``prior`` family) alone over the domain
    chunks, with a progress bar; returns the result rows."""
    from torchnav.world.env import make_world
    from torchnav.world.metrics import domain_results

    results = []
    with _bar(total, "learned planner", "map") as bar:
        for doms in chunks:
            world = make_world(doms, config, device)
            stats: dict = {}
            state, _ = family.rollout(world, stats=stats)
            rows = domain_results(world, state)
            for r, d, f in zip(rows, stats["deviations"].tolist(), stats["fallbacks"].tolist()):
                r["deviations"], r["fallbacks"] = int(d), int(f)
            results += rows
            bar.update(len(doms))
    return results


def _planner_price(fam) -> str:
    """What an unknown cell costs the learned planner of ``fam`` (its ``lam``, price and trust rules), in words."""
    occ = "q" if fam.price == "absolute" else "max(0, q - qbar)"
    if fam.trust == "always":
        return f"1 + {fam.lam:g} {occ}"
    return f"1 + {fam.lam:g} trust {occ}, trust from the prior's skill so far"


def _prior_family(target: Path):
    """The trained ``prior`` family of a run folder or checkpoint (``torchnav naive --prior RUN``)."""
    from torchnav.errors import ConfigError
    from torchnav.learn.runs import load_run

    run = load_run(target)
    if run.cfg.prior is None:
        raise ConfigError("--prior", f"{target} has no learned prior (expected a run trained with a [prior] table, "
                          "e.g. --config transfer)")
    pset, _, _ = _run_pset(run)
    return pset.family("prior")


def cmd_naive(args) -> int:
    from torchnav.world.metrics import format_table, summarize

    config = _env_config(args)
    if args.prior is not None and args.unknown_cost is not None:
        from torchnav.errors import ConfigError

        raise ConfigError("--prior", "the learned planner prices unknown cells itself (drop --unknown-cost)")
    fam = _prior_family(Path(args.prior)) if args.prior is not None else None
    total, chunks = _domain_chunks(args)
    if fam is not None:
        results = _planner_results(chunks, total, config, args.device, fam)
        title = (f"learned planner pi_L of {args.prior} (unknown cells cost {_planner_price(fam)}), "
                 f"vision={config.vision}, r={config.radius:g}")
    elif args.unknown_cost is not None and args.unknown_cost != 1:
        from torchnav.world.env import make_world
        from torchnav.world.metrics import domain_results
        from torchnav.world.planning import cautious_rollout

        results = []
        with _bar(total, "cautious", "map") as bar:
            for doms in chunks:
                world = make_world(doms, config, args.device)
                stats: dict = {}
                state, _ = cautious_rollout(world, args.unknown_cost, stats=stats)
                rows = domain_results(world, state)
                for r, d in zip(rows, stats["deviations"].tolist()):
                    r["deviations"] = int(d)
                results += rows
                bar.update(len(doms))
        title = f"cautious planner (unknown cells cost {args.unknown_cost:g}), vision={config.vision}, r={config.radius:g}"
    else:
        results = _naive_results(chunks, total, config, args.device)
        title = f"naive planner pi_0, vision={config.vision}, r={config.radius:g}"
    summary = summarize(results)
    out = {"domains": results, "summary": summary}
    if results and "deviations" in results[0]:  # the cautious and learned planners: steps off pi_0's action
        out["deviation_rate"] = sum(r["deviations"] for r in results) / max(1, sum(r["length"] for r in results))
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(format_table(results, summary, title=title, cap_factor=config.cap_factor))
        if "deviation_rate" in out:
            print(f"deviating from pi_0: {100 * out['deviation_rate']:.1f}% of the steps")
    return 0


def cmd_maps(args) -> int:
    from torchnav.world.maps import write_movingai
    from torchnav.world.office import office

    out = _check_out(args.out, "--out", folder=True)
    n = _check_n(args)
    out.mkdir(parents=True, exist_ok=True)
    seed = _world(args, "seed")
    with _bar(n, "maps", "map") as bar:
        for i in range(0, n, CHUNK):
            for d in office(n=min(CHUNK, n - i), seed=seed, start=i):
                write_movingai(d, out / f"{d.name}.map")
                bar.update(1)
    print(f"wrote {n} office maps (seed {seed}) to {out}/ as .map + .map.scen")
    return 0


def cmd_render(args) -> int:
    from torchnav.errors import ConfigError
    from torchnav.report.render import save_domain_png
    from torchnav.world.env import make_world
    from torchnav.world.planning import naive_rollout, shortest_path

    out = Path(args.out)
    _check_out(out if out.suffix.lower() == ".png" else out.with_name(out.name + ".png"), "--out", folder=False)  # what save_png writes
    domains = _domains(args)
    if not 0 <= args.index < len(domains):
        raise ConfigError("--index", f"must be in 0..{len(domains) - 1}, got {args.index}")
    d = domains[args.index]
    world = make_world([d], _env_config(args), args.device)
    state, traj = naive_rollout(world, record=True)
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


# --------------------------------------------------------------------------------------------------
# eval and genes: a pool file, the built-in naive pool, or a run folder
# --------------------------------------------------------------------------------------------------
def _is_run(target: Path) -> bool:
    return target.is_dir() or target.name == "checkpoint.pt"


def _refuse_world_args_for_run(args) -> None:
    from torchnav.errors import ConfigError

    for name, flag in (("n", "--n"), ("seed", "--seed"), ("vision", "--vision"), ("radius", "--radius"),
                       ("cap_factor", "--cap-factor")):
        if getattr(args, name) is not None:
            raise ConfigError(flag, "a run is evaluated with its own world settings and domains "
                              "(give map files to evaluate it elsewhere, or --heldout)")


def _pool_file(target: Path, device):
    """``(pool, predicate set)`` of a pool file."""
    from torchnav.policy.genes import load_pool
    from torchnav.policy.predicates import predicate_set

    pool = load_pool(target, device=device)
    spec = pool.spec
    pset = predicate_set(spec.get("preset") or "paper", int(spec["H"]), int(spec["W"]), radius=spec["radius"])
    pset.check_spec(spec, source=str(target))
    return pool, pset


def _run_pset(run):
    from torchnav.world.sets import load_sets

    train, held, shape = load_sets(run.cfg.train_domains, run.cfg.heldout_domains)
    return run.predicate_set(shape), train, held


def _refuse_max_over_keyed(pool, fusion: str, own: str = "vote") -> None:
    """``--fusion max`` over keyed covering genes learned under vote: refused, with the reason.

    Under pi_2 a weight only counts inside its action's camp, so a covering gene's vote 1 beats the naive
    seeds' vote (below 1, ``seed_margin``) whatever the weights. Under pi_1 the largest ``w * c`` wins,
    and the seeds' weights grow with every episode's credit while a covering gene's stays near
    ``w_cover``: the seed of pi_0's action outweighs every covering gene and the pool acts as pi_0."""
    from torchnav.errors import ConfigError

    kg = pool.keyed
    if fusion != "max" or own == "max" or kg is None or not bool(kg.alive.any()):
        return
    seeds = float(pool.weight[:, :3].max())
    cover = float(kg.weight[kg.alive].max())
    raise ConfigError("--fusion", f"max (pi_1) over this pool's keyed covering genes, learned under vote, would act "
                      f"exactly as pi_0: the largest w * c wins, and the naive seeds' weights (up to {seeds:.2f}) "
                      f"times their vote outweigh every covering gene (w <= {cover:.2f}, c = 1 at its key); "
                      f"evaluate it with its own rule ({own})")


def _naive_target(preset, domains=(), radius=WORLD_DEFAULTS["radius"], device="cpu"):
    """``(pool, predicate set)`` of the built-in ``naive`` pool (the 3 naive genes) over ``domains``
    (none: the default office shape)."""
    from torchnav.policy.genes import naive_pool
    from torchnav.policy.predicates import predicate_set
    from torchnav.world.sets import common_shape

    shape = common_shape(domains) if domains else (100, 100)
    pset = predicate_set(preset or "paper", *shape, radius=radius)
    return naive_pool(pset, device=device), pset


def cmd_eval(args) -> int:
    """Evaluate a fixed pool (a pool file, ``naive``, a run folder or a checkpoint) next to pi_0."""
    from torchnav.errors import ConfigError
    from torchnav.policy.rollout import evaluate_pools

    target = Path(args.pool)
    if args.pool != "naive" and args.predicates is not None:
        raise ConfigError("--predicates", "only for the built-in 'naive' pool (a pool file or a run carries its own "
                          "predicate set)")
    if args.pool != "naive" and _is_run(target):
        return _eval_run(args, target)
    what = "'naive'" if args.pool == "naive" else f"{target} (a pool file)"
    if args.heldout:
        raise ConfigError("--heldout", "needs a run folder (its held-out domains); for a pool file or 'naive' "
                          "give the maps (files, or --n / --seed)")
    if args.best:
        raise ConfigError("--best", f"needs a training run folder (its best frozen pools), not {what}")
    fusion = args.fusion or "vote"
    domains = _domains(args)
    config = _env_config(args)
    if args.pool == "naive":
        pool, pset = _naive_target(args.predicates, domains, config.radius, args.device)
    else:
        pool, pset = _pool_file(target, args.device)
    _refuse_max_over_keyed(pool, fusion)
    res = evaluate_pools(pset, pool, domains, config, fusion, args.device)
    naive = None if args.pool == "naive" else _naive_results([domains], len(domains), config, args.device)
    P = pool.shape[0]
    pools = [{"name": f"{args.pool}[{p}]" if P > 1 else args.pool, "fusion": fusion, **res[p]} for p in range(P)]
    _print_pools(args, pools, naive, config.cap_factor, lambda pl: f"pool {pl['name']}, fusion {fusion}")
    return 0


def _eval_run(args, target: Path) -> int:
    from torchnav.learn.runs import load_run
    from torchnav.policy.rollout import evaluate_pools
    from torchnav.world.metrics import summarize

    _refuse_world_args_for_run(args)
    run = load_run(target, best=args.best)
    _refuse_max_over_keyed(run.pool, args.fusion, run.cfg.learn.fusion)
    pset, train, held = _run_pset(run)
    if args.maps:
        from torchnav.world.maps import load_many

        domains = load_many(args.maps, recursive=args.recursive)
        if args.heldout:
            from torchnav.errors import ConfigError

            raise ConfigError("--heldout", "cannot be combined with map files (evaluate on one or the other)")
    else:
        domains = held if args.heldout else train
    fusion = args.fusion or run.cfg.learn.fusion
    fam = pset.family("prior")
    together = fam is not None and run.pool.keyed is None and run.pool.shape[1] >= 6
    if together:  # pi_L alone as one more pool: on each floor its robot and the pools' share the planner
        from torchnav.policy.genes import cat_pools, prior_pool

        both = cat_pools([run.pool, prior_pool(pset, run.pool.shape[1], run.pool.device)])
        res = evaluate_pools(pset, both, domains, run.cfg.env, fusion, args.device)
        res, planner = res[:-1], res[-1]["domains"]
    else:
        res = evaluate_pools(pset, run.pool, domains, run.cfg.env, fusion, args.device)
        if fam is not None:
            planner = _planner_results([domains], len(domains), run.cfg.env, args.device, fam)
    naive = _naive_results([domains], len(domains), run.cfg.env, args.device)
    pools = []
    for p, (spec, r) in enumerate(zip(run.cfg.pools, res)):
        gen = run.best[p]["generation"] + 1 if run.best is not None else run.generation
        pools.append({"name": spec.name, "potential": spec.potential, "M0": spec.M0, "dM": spec.dM,
                      "fusion": fusion, "kind": run.kind, "best": run.best is not None, "generation": gen, **r})
    what = "generation" if run.kind == "train" else "rounds"
    if fam is not None:  # the learned heuristic alone, beside the pools that use it
        rate = sum(r["deviations"] for r in planner) / max(1, sum(r["length"] for r in planner))
        pools.append({"name": "learned planner", "potential": None, "kind": "planner", "best": False,
                      "generation": run.generation, "domains": planner, "summary": summarize(planner),
                      "deviation_rate": rate})
    _print_pools(args, pools, naive, run.cfg.env.cap_factor, lambda pl: (
        f"the learned planner pi_L alone (unknown cells cost {_planner_price(fam)})" if pl.get("kind") == "planner" else
        f"pool {pl['name']} ({pl['potential']}), {'best frozen pool, after ' if pl['best'] else ''}{what} {pl['generation']}"))
    return 0


def _print_pools(args, pools, naive, cap_factor, title) -> None:
    from torchnav.world.metrics import format_table, summarize

    if args.json:
        out = {"pools": pools}
        if len(pools) == 1 and "potential" not in pools[0]:
            out = {"domains": pools[0]["domains"], "summary": pools[0]["summary"]}
        if naive is not None:
            out["naive"] = {"domains": naive, "summary": summarize(naive)}
        print(json.dumps(out, indent=2))
        return
    for pl in pools:
        print(format_table(pl["domains"], pl["summary"], title=title(pl), naive=naive, cap_factor=cap_factor))
        if "deviation_rate" in pl:
            print(f"deviating from pi_0: {100 * pl['deviation_rate']:.1f}% of the steps")
        print()


def cmd_genes(args) -> int:
    """Print a run's (or pool file's, or the built-in naive pool's) genes as readable rules, strongest first."""
    from torchnav.errors import ConfigError
    from torchnav.policy.genes import describe

    target = Path(args.run)
    if args.run == "naive":
        pool, pset = _naive_target("paper")
        names, head = ["naive"], "naive: the built-in pool of the 3 naive genes (pi_0)"
    elif _is_run(target):
        from torchnav.learn.runs import load_run

        run = load_run(target)
        pool, names = run.pool, run.pool_names
        pset = _run_pset(run)[0]
        head = f"{target}: {run.kind} run, {'generation' if run.kind == 'train' else 'rounds'} {run.generation}"
    else:
        pool, pset = _pool_file(target, "cpu")
        names = [f"{target.name}[{p}]" for p in range(pool.shape[0])]
        head = f"{target}: pool file"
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
        print(describe(pool, pset.names, k=args.top, p=p, terms=args.terms))
    return 0


# --------------------------------------------------------------------------------------------------
# train, tune, figures
# --------------------------------------------------------------------------------------------------
def _config_file(arg: str | None, default: str, kind: str = "run") -> Path:
    """The file ``--config`` names: none, the built-in ``default``; a built-in name (``paper``,
    ``quick``, ...), the packaged file; anything else, a path."""
    from torchnav.errors import ConfigError

    builtin = builtin_configs(kind)
    if arg is None or arg in builtin:
        return builtin[arg or default]
    path = Path(arg)
    if path.suffix != ".toml" and "/" not in arg and os.sep not in arg and not path.exists():
        raise ConfigError("--config", f"unknown {'sweep ' if kind == 'sweep' else ''}config {arg!r} (expected a TOML "
                          f"file or a built-in name: {', '.join(builtin)})")
    return path


def _run_config(args, default: str):
    """``(config, run name, run folder)`` of ``train``/``tune``: the TOML file (``default``, a built-in
    name, without ``--config``), ``--set`` and ``--device`` overrides, ``--name`` (default: the
    config's name; a plain folder name inside ``--runs``). Refuses a run folder that cannot be written."""
    from dataclasses import replace

    from torchnav.learn.config import load_config
    from torchnav.learn.runs import check_run_dir, check_run_name

    path = _config_file(args.config, default)
    overrides = list(args.set or [])
    if args.device:
        overrides.append(f'device="{args.device}"')
    cfg = load_config(path, overrides)
    _check_device(cfg.device, "--device" if args.device else "device")
    name = check_run_name(args.name if args.name is not None else cfg.name, "--name" if args.name is not None else "name")
    run_dir = _check_out(Path(args.runs) / name, "--runs", folder=True)
    check_run_dir(run_dir, args.resume, args.overwrite)
    return replace(cfg, name=name), name, run_dir


def _checkpoint_of(command: str) -> str:
    """The file name of a ``train`` or ``tune`` run's checkpoint."""
    from torchnav.learn.runs import CHECKPOINT, TUNE_CHECKPOINT

    return {"train": CHECKPOINT, "tune": TUNE_CHECKPOINT}[command]


def _resumable(args, run_dir: Path) -> bool:
    """``--resume`` needs the command's own checkpoint in the run folder (a folder of the other command, or
    of an older torchnav, is refused rather than started again in place)."""
    from torchnav.errors import ConfigError

    if not args.resume:
        return False
    ckpt = _checkpoint_of(args.command)
    if not (run_dir / ckpt).exists():
        raise ConfigError("--resume", f"{run_dir} has no {ckpt} to resume "
                          f"(not a {args.command} run, or none of it finished; use --overwrite to start again)")
    return True


def _interrupted(args, run_dir: Path) -> int:
    """Ctrl-C in ``train``/``tune``: say what was kept and the exact command that continues."""
    import shlex

    argv = [a for a in args.argv if a != "--overwrite"]
    kept = (run_dir / _checkpoint_of(args.command)).exists()
    cmd = shlex.join(["torchnav", *argv, *([] if "--resume" in argv or not kept else ["--resume"])])
    what = "every finished generation is in its checkpoint" if args.command == "train" else "every finished round is in its checkpoint"
    print(f"torchnav: interrupted; {what if kept else 'nothing was finished yet'}; continue with: {cmd}", file=sys.stderr)
    return 130


def _costs_line(pools: dict) -> str:
    """Per pool: the learning episodes' mean C, then ``f`` the frozen pool's on the training domains
    (``<`` after it: worse than its best, so an ``elitist`` run sent it back to the best, of generation
    ``g`` or the initial pool, ``<start``) and ``h`` on the held-out domains when they were evaluated
    this generation."""
    parts = []
    for k, v in pools.items():
        frozen = f" f{v['frozen']['mean_cost']:.3f}" if "frozen" in v else ""
        if v.get("reverted"):
            g = v["best"]["generation"]
            frozen += " <start" if g < 0 else f" <g{g}"
        held = f" h{v['heldout']['mean_cost']:.3f}" if "heldout" in v else ""
        parts.append(f"{k} {v['mean_cost']:.3f}{frozen}{held}")
    return "  ".join(parts)


def cmd_train(args) -> int:
    from torchnav.learn.runs import prepare_run_dir
    from torchnav.learn.train import Trainer

    cfg, name, run_dir = _run_config(args, "paper")
    # the trainer validates the config and loads the maps; it writes nothing before its first generation
    tr = Trainer.resume(run_dir, cfg) if _resumable(args, run_dir) else Trainer(cfg, run_dir)
    prepare_run_dir(run_dir, args.resume, args.overwrite)
    if not tr.prior_ready:  # the learned family's network first ([prior]; minutes on 2 cores)
        pc = cfg.prior
        what = f"copying the trained prior of {pc.load}" if pc.load else (
            f"training the occupancy prior on {pc.domains.n} floors ({pc.epochs} epochs)")
        print(f"{what} ...", flush=True)
        t0 = time.perf_counter()
        try:
            tr.fit_prior()
        except KeyboardInterrupt:
            return _interrupted(args, run_dir)
        print(f"prior ready in {time.perf_counter() - t0:.0f} s (TensorBoard: prior/loss)", flush=True)
    bar = _bar(cfg.generations, f"train {name}", "gen")
    bar.update(tr.generation)

    def report(m):
        line = _costs_line(m["pools"])
        bar.set_postfix_str(f"C {line}", refresh=False)
        bar.update(1)
        if bar.disable:
            keys = " ".join(f"{k} {v['covering_genes']}" for k, v in m["pools"].items() if "covering_genes" in v)
            devs = " ".join(f"{k} {100 * v['deviation_rate']:.1f}%" for k, v in m["pools"].items())
            print(f"generation {m['generation']:3d}  C {line}  deviations {devs}" + (f"  keys {keys}" if keys else "")
                  + f"  ({m['robot_steps_per_s']:.0f} robot-steps/s)", flush=True)

    try:
        tr.train(callback=report)
    except KeyboardInterrupt:
        bar.close()
        return _interrupted(args, run_dir)
    bar.close()
    print(f"run {name}: {tr.generation} generations, checkpoint and TensorBoard events in {run_dir}/")
    return 0


def cmd_tune(args) -> int:
    from torchnav.learn.gradient import Tuner
    from torchnav.learn.runs import prepare_run_dir

    cfg, name, run_dir = _run_config(args, "tune")
    # the tuner validates the config and loads the maps; it writes nothing before run()
    tuner = Tuner.resume(run_dir, cfg) if _resumable(args, run_dir) else Tuner(cfg, run_dir)
    prepare_run_dir(run_dir, args.resume, args.overwrite)
    bar = _bar(cfg.tune.rounds + 1, f"tune {name}", "round")
    bar.update(tuner.round)

    def report(m):
        parts = []
        for k, v in m["pools"].items():
            held = f" heldout {v['heldout']['mean_cost']:.3f}" if "heldout" in v else ""
            parts.append(f"{k} C {v['mean_cost']:.3f}{held} dev {100 * v['deviation_rate']:.1f}%")
        bar.set_postfix_str(_costs_line(m["pools"]), refresh=False)
        bar.update(1)
        if bar.disable:
            print(f"round {m['round']:2d}  " + "  ".join(parts) + f"  ({m['seconds']:.1f} s)", flush=True)

    try:
        tuner.run(callback=report)
    except KeyboardInterrupt:
        bar.close()
        return _interrupted(args, run_dir)
    bar.close()
    print(f"run {name}: best pools in {run_dir / 'pool.pt'} (torchnav eval {run_dir}), "
          f"TensorBoard events and history.json in {run_dir}/")
    return 0


def cmd_figures(args) -> int:
    from torchnav.errors import ConfigError
    from torchnav.learn.runs import load_run
    from torchnav.report.figures import draw_run_figures
    from torchnav.world.sets import load_sets

    run = load_run(args.run)
    if run.kind != "train":
        raise ConfigError("run", f"{args.run} is a tuning run (torchnav tune): the figures need a training run's "
                          f"per-generation history (torchnav train); evaluate it with torchnav eval {args.run}")
    if args.pool is not None and args.pool not in run.pool_names:
        raise ConfigError("--pool", f"no pool {args.pool!r} (expected one of {run.pool_names})")
    if not run.history:
        raise ConfigError("run", f"{args.run} has no finished generation yet (nothing to draw)")
    out = _check_out(args.out, "--out", folder=True)
    train, _, shape = load_sets(run.cfg.train_domains, run.cfg.heldout_domains)
    for f in draw_run_figures(run.history, train[0], run.cfg.env, shape, out, pool=args.pool):
        print(f"wrote {f}")
    return 0


def _sweep_table(plan: dict, records: list) -> tuple[list, str]:
    from torchnav.sweep.table import format_table, rows

    settings = [(s["label"], s["values"]) for s in plan["settings"]]
    pools = [p["name"] for p in plan["trials"][0]["config"]["pools"]]
    table = rows(records, settings, pools)
    done = sum(r["status"] == "finished" for r in records)
    reps = len(plan["trials"]) // max(1, len(settings))
    title = (f"sweep {plan['name']}: {len(settings)} setting(s) x {reps} seed(s), {done} of {len(records)} trials "
             f"finished; final pools, mean and 95% interval over seeds")
    return table, format_table(table, records, title)


def _sweep_lock(sweep_dir: Path):
    """An exclusive lock on ``runs/.NAME.sweep-lock`` (beside the sweep folder, which ``--overwrite``
    removes): a second driver on the same sweep (a ``--resume`` while the first still runs) is refused
    instead of running the same trials twice. Where ``fcntl`` is missing (Windows), no lock."""
    from torchnav.errors import ConfigError

    try:
        import fcntl
    except ImportError:
        return None
    sweep_dir.parent.mkdir(parents=True, exist_ok=True)
    f = open(sweep_dir.parent / f".{sweep_dir.name}.sweep-lock", "w")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise ConfigError("--name", f"another torchnav sweep is running in {sweep_dir} (wait for it, or stop it "
                          "before --resume)") from None
    return f


def cmd_sweep(args) -> int:
    from torchnav.errors import ConfigError
    from torchnav.files import atomic_write_json, atomic_write_text
    from torchnav.learn.runs import check_run_dir, check_run_name, prepare_run_dir

    if args.report is not None:
        for flag, val in (("--config", args.config), ("--resume", args.resume), ("--overwrite", args.overwrite),
                          ("--address", args.address), ("--cpus", args.cpus), ("--name", args.name)):
            if val not in (None, False):
                raise ConfigError(flag, "cannot be combined with --report (it prints a finished sweep's table)")
        from torchnav.sweep.runner import read_plan, sweep_records
        from torchnav.sweep.table import to_json

        sweep_dir = Path(args.report)
        plan = read_plan(sweep_dir)
        records = sweep_records(sweep_dir)
        table, text = _sweep_table(plan, records)
        print(json.dumps(to_json(table, records, plan["name"]), indent=2) if args.json else text)
        return 0 if all(r["status"] == "finished" for r in records) else 1
    from torchnav.sweep.spec import load_sweep

    spec = load_sweep(_config_file(args.config, "sweep", kind="sweep"))
    if args.address is not None and args.cpus is not None:
        raise ConfigError("--cpus", "is for a local Ray; a cluster (--address) has its own CPUs")
    if args.cpus is not None and args.cpus < 1:
        raise ConfigError("--cpus", f"must be >= 1, got {args.cpus}")
    if args.address is None and spec.cpus_per_trial > (args.cpus or os.cpu_count() or 1):
        raise ConfigError("cpus_per_trial", f"is {spec.cpus_per_trial:g}, more than the local Ray's "
                          f"{args.cpus or os.cpu_count()} CPUs (--cpus): no trial could start", str(spec.source))
    name = check_run_name(args.name if args.name is not None else spec.name, "--name" if args.name else "name")
    sweep_dir = _check_out(Path(args.runs) / name, "--runs", folder=True)
    check_run_dir(sweep_dir, args.resume, args.overwrite)
    plan = spec.to_dict() | {"name": name}
    from torchnav.sweep.runner import PLAN, RESULTS, import_ray, read_plan, run_sweep
    from torchnav.sweep.table import to_csv, to_json

    if args.resume:
        saved = read_plan(sweep_dir)
        if [(t["name"], t["config"]) for t in saved["trials"]] != [(t["name"], t["config"]) for t in plan["trials"]]:
            raise ConfigError("--resume", f"the sweep file gives other trials than the sweep in {sweep_dir} "
                              "(resume needs the same sweep file and base config)")
    import_ray()  # the missing extra is named before anything is written
    lock = _sweep_lock(sweep_dir)  # held until this process ends
    prepare_run_dir(sweep_dir, args.resume, args.overwrite)
    atomic_write_json(plan, sweep_dir / PLAN)
    where = args.address or f"a local Ray ({args.cpus or os.cpu_count()} CPUs)"
    out = sys.stderr if args.json else sys.stdout  # with --json, stdout holds only the JSON
    echo = lambda line: print(line, file=out, flush=True)  # noqa: E731
    echo(f"sweep {name}: {len(plan['trials'])} trials on {where}, {plan['cpus_per_trial']:g} CPU(s) each; "
         f"runs in {sweep_dir}/ (TensorBoard: tensorboard --logdir {sweep_dir})")
    try:
        records = run_sweep(plan, sweep_dir, address=args.address, cpus=args.cpus, resume=args.resume, echo=echo)
    except KeyboardInterrupt:
        if lock is not None:
            lock.close()
        argv = [a for a in args.argv if a != "--overwrite"]
        import shlex

        print("torchnav: interrupted; finished trials are kept; continue with: "
              + shlex.join(["torchnav", *argv, *([] if "--resume" in argv else ["--resume"])]), file=sys.stderr)
        return 130
    if lock is not None:
        lock.close()
    table, text = _sweep_table(plan, records)
    atomic_write_text(to_csv(table), sweep_dir / f"{RESULTS}.csv")
    atomic_write_json(to_json(table, records, name), sweep_dir / f"{RESULTS}.json")
    if args.json:  # stdout is one JSON object
        print(json.dumps(to_json(table, records, name), indent=2))
    else:
        print(text)
        print(f"table in {sweep_dir}/{RESULTS}.csv and {RESULTS}.json; again with: torchnav sweep --report {sweep_dir}")
    return 0 if all(r["status"] == "finished" for r in records) else 1


# --------------------------------------------------------------------------------------------------
# the parser
# --------------------------------------------------------------------------------------------------
class _Version(argparse.Action):
    """``--version``: the installed distribution's version (read only when asked: start-up stays fast)."""

    def __init__(self, option_strings, dest, **kw):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        from importlib.metadata import PackageNotFoundError, version

        try:
            v = version("torchnav")
        except PackageNotFoundError:
            import torchnav

            v = f"{torchnav.__version__} (not installed: run from a source tree)"
        print(f"torchnav {v}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="torchnav", description="Evolving LCS navigation policies in partially observable grids.")
    ap.add_argument("--version", action=_Version, help="print torchnav's version (from the package metadata) and exit")
    names = list(builtin_configs())
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("naive", help="evaluate the naive freespace planner pi_0")
    _add_maps(p)
    _add_world_args(p)
    p.add_argument("--unknown-cost", type=float, default=None, metavar="K",
                   help="plan with unknown cells costing K (> 0) instead of 1: the cautious planner, not pi_0 "
                        "(replans every step, ~2 ms per robot-step)")
    p.add_argument("--prior", default=None, metavar="RUN",
                   help="the learned planner pi_L of a run trained with a [prior] table (e.g. runs/transfer): "
                        "unknown cells priced by its network's predicted occupancy q, with the run's lam, price and "
                        "trust rules ([prior])")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=cmd_naive)

    p = sub.add_parser("maps", help="write the generated office maps as Moving AI .map + .map.scen")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--n", type=int, default=None, help="number of maps (default 20)")
    p.add_argument("--seed", type=int, default=None, help="generator seed (default 0)")
    p.set_defaults(func=cmd_maps)

    p = sub.add_parser("render", help="draw a domain with the naive path as a PNG (the paper's Figure 2)")
    _add_maps(p)
    _add_world_args(p)
    p.add_argument("--index", type=int, default=0, help="which domain of the set (default 0)")
    p.add_argument("--out", required=True, help="PNG file to write ('.png' is added if missing)")
    p.add_argument("--triangles", action="store_true", help="mark each step with a heading triangle")
    p.add_argument("--shortest", action="store_true", help="also draw a shortest path")
    p.add_argument("--memory", action="store_true", help="shade the cells the robot never saw")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("eval", help="evaluate a fixed gene pool (file, 'naive', run folder or checkpoint) next to pi_0")
    p.add_argument("pool", help="a pool file, 'naive' (the 3 naive genes), a run folder (train or tune) or a checkpoint.pt")
    _add_maps(p)
    _add_world_args(p)
    p.add_argument("--predicates", default=None,
                   help="predicate preset for the built-in 'naive' pool (default paper; refused for a pool file or a run)")
    p.add_argument("--fusion", choices=["max", "vote"], default=None,
                   help="fusion rule (default: vote for pool files, the run's own rule for runs); max is refused for "
                        "pools with keyed covering genes learned under vote (they would act exactly as pi_0)")
    p.add_argument("--heldout", action="store_true", help="for a run: evaluate on its held-out domains")
    p.add_argument("--best", action="store_true",
                   help="for a training run: its best frozen pools (lowest frozen training cost at an evaluation) "
                        "instead of the last (refused for a pool file or 'naive')")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=cmd_eval)

    p = sub.add_parser("genes", help="print a run's (or pool file's) genes as readable rules")
    p.add_argument("run", help="a run folder (train or tune), a checkpoint.pt, a pool file or 'naive' (the 3 naive genes)")
    p.add_argument("--pool", default=None, help="only this pool of the run (default: every pool)")
    p.add_argument("--top", type=int, default=10, help="genes per pool, heaviest first (default 10)")
    p.add_argument("--terms", type=int, default=4, help="terms printed per condition (default 4)")
    p.set_defaults(func=cmd_genes)

    p = sub.add_parser("train", help="train gene pools (TensorBoard events and checkpoints in runs/NAME/)")
    p.add_argument("--config", default=None, metavar="NAME|FILE",
                   help=f"a built-in run file by name ({', '.join(names)}; default paper, the paper's experiment) "
                        "or the path of a TOML run file")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config value (repeatable), e.g. learn.beta=2")
    p.add_argument("--name", default=None, help="run name, a folder inside --runs (default: the config's name)")
    p.add_argument("--runs", default="runs", help="folder of runs (default runs/)")
    p.add_argument("--resume", action="store_true", help="continue an existing run")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run")
    p.add_argument("--device", default=None, help="torch device (overrides the config)")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("tune", help="tune alpha by gradient on the true-map regret (DAgger); pools in runs/NAME/pool.pt")
    p.add_argument("--config", default=None, metavar="NAME|FILE",
                   help=f"a built-in run file by name (default tune; also {', '.join(n for n in names if n != 'tune')}) "
                        "or the path of a TOML run file (its [tune] table)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config value (repeatable), e.g. tune.lr=0.1")
    p.add_argument("--name", default=None, help="run name, a folder inside --runs (default: the config's name)")
    p.add_argument("--runs", default="runs", help="folder of runs (default runs/)")
    p.add_argument("--resume", action="store_true", help="continue an existing run after its last finished round")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run")
    p.add_argument("--device", default=None, help="torch device (overrides the config)")
    p.set_defaults(func=cmd_tune)

    sweeps = list(builtin_configs("sweep"))
    p = sub.add_parser("sweep", help="train a run file over settings and seeds on Ray Tune (the [sweep] extra); "
                                     "a table over seeds")
    p.add_argument("--config", default=None, metavar="NAME|FILE",
                   help=f"a sweep file: a built-in one by name ({', '.join(sweeps)}; default sweep) or a path")
    p.add_argument("--name", default=None, help="sweep name, a folder inside --runs (default: the sweep file's name)")
    p.add_argument("--runs", default="runs", help="folder of runs (default runs/); each trial is runs/NAME/TRIAL/")
    p.add_argument("--address", default=None, metavar="ADDR",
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
    """Parse ``argv``; options may follow positional arguments (``naive A.map --json B.map``).

    argparse's intermixed parsing does not combine with subcommands, so the command picks its own
    subparser, which then parses the rest intermixed.
    """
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
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("torchnav: interrupted (checkpoints and pool files are written atomically)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
