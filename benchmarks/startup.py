"""Start-up: wall time of ``torchnav --help``, ``torchnav train --help`` and ``torchnav naive --n 1``
(after one untimed run, so the numba kernels are compiled and cached), and which heavy modules
``--help`` loads (none: it imports neither torch nor numba).

Prints one JSON object (the median of ``--repeat`` runs of each, in fresh interpreters).

    python benchmarks/startup.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")


def wall(args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "torchnav", *args], cwd=ROOT, env=ENV, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    cases = {"help": ["--help"], "train_help": ["train", "--help"], "naive_n1": ["naive", "--n", "1"]}
    wall(cases["naive_n1"])  # compiles and caches the kernels on a fresh clone
    out = {k: round(statistics.median(wall(a) for _ in range(args.repeat)), 3) for k, a in cases.items()}
    code = ("import sys\nfrom torchnav.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print('heavy:' + ','.join(m for m in ('torch', 'numba', 'numpy') if m in sys.modules))")
    heavy = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=ENV, capture_output=True, text=True, check=True)
    loaded = heavy.stdout.strip().splitlines()[-1].removeprefix("heavy:")
    print(json.dumps({"seconds": out, "targets_s": {"help": 0.5, "naive_n1": 2.0},
                      "help_imports": loaded.split(",") if loaded else []}, indent=2))


if __name__ == "__main__":
    main()
