"""The policy model: predicates, gene pools, conditions, fusion rules and rollouts of a fixed pool.

Built on :mod:`torchnav.world` (and :mod:`torchnav.errors`, :mod:`torchnav.files`); knows nothing of
reporting, environments or learning:

* :mod:`~torchnav.policy.observation` the observation (what a policy may know at one step), make_observation
* :mod:`~torchnav.policy.predicates`  predicate families (tensor feature extractors) and preset sets
* :mod:`~torchnav.policy.predicate_kernels`  the compiled dead-end flood fill
* :mod:`~torchnav.policy.occupancy`   the learned occupancy prior (a CNN) that the ``prior`` family owns
* :mod:`~torchnav.policy.genes`       the gene pool (a struct of tensors), pool files, readable genes
* :mod:`~torchnav.policy.conditions`  gene conditions, incremental and dense
* :mod:`~torchnav.policy.fusion`      the fusion rules pi_1 (max) and pi_2 (vote)
* :mod:`~torchnav.policy.keys`        state codes and origin fingerprints (the keyed genes' keys)
* :mod:`~torchnav.policy.guard`       the loop guard: pi_0's action at a repeated state
* :mod:`~torchnav.policy.rollout`     episodes of a fixed pool, batched over pools and domains
* :mod:`~torchnav.policy.planner`     episodes of the learned planner pi_L alone, under the loop guard
"""
