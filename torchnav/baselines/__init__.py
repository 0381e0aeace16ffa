"""Other learners beside the LCS, on the same task and the same maps (``benchmarks/baselines.py``).

The top library layer (only :mod:`torchnav.cli` is above it), built on every layer below:

* :mod:`~torchnav.baselines.common`     evaluating any policy on a domain list; wall-time budgets
* :mod:`~torchnav.baselines.ppo`        PPO (stable-baselines3) on the vector environment
* :mod:`~torchnav.baselines.imitation`  DAgger with a small CNN over the memory window, taught by the true-map expert
* :mod:`~torchnav.baselines.evo`        a genetic algorithm (EvoTorch) over a gene pool's alpha
* :mod:`~torchnav.baselines.xcs`        XCSF, the classifier system (optional, GPL: imported only when installed)

Each ``train_*`` function takes the training domains, the environment options and a wall-time budget in
seconds, and returns a policy plus the robot-steps it used. The extras ``[baselines]`` (PPO, EvoTorch)
and ``[xcsf]`` hold their dependencies.
"""
