"""The world: domains, map files, the office generator, the batched grid simulator, the planners.

The first layer above :mod:`torchnav.errors` and :mod:`torchnav.files` (it imports nothing else of the package):

* :mod:`~torchnav.world.headings` the heading/action table (steps, names, turn rule) every layer uses
* :mod:`~torchnav.world.domain`   one navigation problem (true grid, start, goal, heading)
* :mod:`~torchnav.world.maps`     map files, read by suffix: one module per format (``movingai``
  ``.map``/``.scen``, ``ascii``, ``ros`` YAML + PGM) and ``common``, what the readers share
* :mod:`~torchnav.world.office`   the seeded office-floor generator (the default domains)
* :mod:`~torchnav.world.sets`     domain sets of a run (generated or read from files)
* :mod:`~torchnav.world.env`      ``World``/``State``, ``reset``/``step``: the batched simulator
* :mod:`~torchnav.world.kernels`  compiled (numba) BFS, incremental distance repair, fused planners
* :mod:`~torchnav.world.planning` memory-map distance fields, the naive planner pi_0, the cautious planner
* :mod:`~torchnav.world.dial`     the learned planner pi_L: Dial's search priced by an occupancy model
* :mod:`~torchnav.world.metrics`  episode costs and their summaries
"""
