"""Learning: run configuration, potentials and credit, selection and genetic operators, the trainer,
gradient-tuned alpha, and run folders.

The top library layer (only :mod:`torchnav.cli` is above it):

* :mod:`~torchnav.learn.config`    typed TOML run files (``TrainConfig``, ``LearnConfig``, ``TuneConfig``, ...)
* :mod:`~torchnav.learn.credit`    potentials, the retrospective buffer, credit shares
* :mod:`~torchnav.learn.genetic`   active zone, death, mutation, crossover, new genes
* :mod:`~torchnav.learn.train`     the LCS trainer (``torchnav train``)
* :mod:`~torchnav.learn.gradient`  gradient-tuned alpha (``torchnav tune``)
* :mod:`~torchnav.learn.runs`      run folders and checkpoints
"""
