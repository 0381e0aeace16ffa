"""Reporting: pictures of domains and paths, TensorBoard event files, the paper's figures.

Built on :mod:`torchnav.world` and :mod:`torchnav.policy`; the environments and the learners
(:mod:`torchnav.envs`, :mod:`torchnav.learn`) draw and log through it, so it never imports them:

* :mod:`~torchnav.report.render`   draw a domain, its memory and paths (matplotlib ``Figure`` objects)
* :mod:`~torchnav.report.tblog`    the TensorBoard tag layout of a run
* :mod:`~torchnav.report.figures`  PNG versions of the paper's four figures from a run's history
"""
