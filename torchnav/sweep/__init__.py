"""Sweeps over seeds and settings on Ray Tune (``torchnav sweep``; the ``[sweep]`` extra).

* :mod:`torchnav.sweep.spec`    sweep files: the base run file, a grid or random search, the seeds,
  expanded into checked trials (no Ray)
* :mod:`torchnav.sweep.table`   the results table over seeds: mean and 95% interval, CSV and JSON (no Ray)
* :mod:`torchnav.sweep.runner`  the trials on Ray Tune: scheduling, retries, resume, results (the only
  module of torchnav that imports Ray, inside its functions)

Importing this package does not import Ray.
"""

from torchnav.sweep.spec import SweepSpec, Trial, load_sweep
from torchnav.sweep.table import format_table, mean_ci, rows

__all__ = ["SweepSpec", "Trial", "format_table", "load_sweep", "mean_ci", "rows"]
