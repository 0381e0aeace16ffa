"""The ``torchnav`` command line: ``naive``, ``maps``, ``render`` (``train``/``eval`` come with learning).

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


def _run_naive(domains, config, device, progress_label="naive"):
    """Roll out pi_0 with a progress bar; returns (world, state, trajectory)."""
    import torch

    from torchnav.env import make_world, reset, step
    from torchnav.planning import MemoryField
    from torchnav.progress import Progress

    world = make_world(domains, config, device)
    state, seen = reset(world)
    field = MemoryField(world, state, "free")
    bar = Progress(world.batch_size, progress_label)
    traj = [torch.cat([state.pos, state.heading[:, None]], dim=1)]
    t = 0
    while not bool(state.done.all()):
        state, seen = step(world, state, field.naive_actions(state))
        field.update(seen)
        traj.append(torch.cat([state.pos, state.heading[:, None]], dim=1))
        t += 1
        if t % 50 == 0:
            bar.update(int(state.done.sum()), extra=f"step {t}")
    bar.update(world.batch_size, extra=f"step {t}", force=True)
    bar.close()
    return world, state, torch.stack(traj)


def cmd_naive(args) -> int:
    from torchnav.metrics import domain_results, format_table, summarize

    domains = _domains(args)
    world, state, _ = _run_naive(domains, _env_config(args), args.device)
    results = domain_results(world, state)
    summary = summarize(results)
    if args.json:
        print(json.dumps({"domains": results, "summary": summary}, indent=2))
    else:
        print(format_table(results, summary, title=f"naive planner pi_0, vision={args.vision}, r={args.radius:g}"))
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
    world, state, traj = _run_naive([d], _env_config(args), args.device)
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


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="torchnav", description="Evolving LCS navigation policies in partially observable grids.")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("naive", help="evaluate the naive freespace planner pi_0")
    _add_world_args(p)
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
