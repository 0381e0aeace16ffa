"""Learning: run configuration, potentials and credit, selection and genetic operators, the trainer,
gradient-tuned alpha, and run folders.

Built on world, policy and report; :mod:`torchnav.baselines` and :mod:`torchnav.cli` sit above it:

* :mod:`~torchnav.learn.config`    typed TOML run files (``TrainConfig``, ``LearnConfig``, ``TuneConfig``, ...)
* :mod:`~torchnav.learn.credit`    potentials, the retrospective step buffer, credit shares
* :mod:`~torchnav.learn.covering`  the covering learner: proposals, its ledger, the length test, hindsight chains
* :mod:`~torchnav.learn.episode`   one learning episode as its phases (decide ... update genes)
* :mod:`~torchnav.learn.genetic`   active zone, death, mutation, crossover, new genes
* :mod:`~torchnav.learn.train`     the LCS trainer (``torchnav train``)
* :mod:`~torchnav.learn.gradient`  gradient-tuned alpha (``torchnav tune``)
* :mod:`~torchnav.learn.runs`      run folders and checkpoints
"""
