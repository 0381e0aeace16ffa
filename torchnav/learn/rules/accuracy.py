"""The accuracy rule: an XCS/XCSF-style classifier system over fuzzy genes (docs/model.md, section 6e),
``[learn] rule = "accuracy"`` with its settings in ``[learn.accuracy]`` (:class:`AccuracyConfig`).

It learns in *single-step* mode from samples (:class:`~torchnav.learn.forks.Samples`): states of a
behaviour policy's episodes on the training floors, each with the payoff of every action ``y [N, 3]``
(what the action costs, in steps, beside the learned planner's action: the forked continuation, or the
one-step true-map regret; :meth:`Samples.payoff`). Per gene (Wilson 1995; Butz and Wilson 2002; Wilson 2002):

* the *match degree* of a gene in a state is its condition ``m = max(c, 0)`` (``c`` the fuzzy condition
  in ``[-1, 1]``); it matches where ``m > 0``. The *action set* of a state and action is the live genes
  of that action that match;
* a *prediction* of the payoff of its action, constant or linear in the predicates of its own condition
  (XCSF), ``p(x) = w_0 + sum_i w_i x_i`` over its terms (``GenePool.predict [P, G, 1 + n]``);
* its *error* (mean absolute error of the prediction), *experience*, *numerosity* (how many copies the
  slot stands for), an *action-set size* estimate and a *fitness* (its accuracy relative to the genes of
  the action sets it takes part in).

An update on a mini-batch of ``N`` states (:func:`update`), every action's payoff being known (the
payoffs of all three actions are measured), updates every matching gene with its own action's payoff;
a gene's batch targets are the ``m``-weighted means over the states it matches (for one state the
update is XCS's own, in its order: experience, prediction, error, action-set size, fitness). The learning
rate is ``max(beta, 1 / experience)`` (the moyenne adaptive modifiee); linear predictions move by the
normalised LMS rule at ``max(eta, 1 / experience)``.

The genetic algorithm runs in action sets (:func:`niche_ga`): where the numerosity-weighted mean time
since an action set's last GA exceeds ``theta_ga`` samples, two parents drawn by fitness breed two
children (uniform crossover with probability ``chi``; the project's Gaussian alpha mutation, a dropped
term and an action mutation); a child that an accurate, experienced, more general parent of the same
action *subsumes* is folded into it (numerosity + 1); otherwise it takes a free slot, an identical gene's
numerosity, or the slot that deletion frees (:func:`delete_one`: deletion votes grow with the action-set
size estimate and, for experienced genes, with low fitness). *Covering* (:func:`cover`): where no gene of
an action matches a state, a gene of that action is made whose condition has ``cover_terms`` terms on
strongly signed predicates of that state (``|x_i| >= cover_min``), so it matches every state that agrees
with it on those few predicates, not one state key.

*More general* is measured, not assumed: on the run's samples, a gene matches every state the other
matches, and more (:func:`more_general`). The policy that acts is the prediction array
(:func:`torchnav.policy.fusion.fuse_prediction`). Tested in tests/learn/test_accuracy.py.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch

from torchnav.errors import ConfigError, check_fields, setting
from torchnav.learn.operators import crossover_alpha, mutate_alpha
from torchnav.learn.rules.base import LearningRule
from torchnav.learn.state import GeneStats, LearnerState
from torchnav.policy.genes import GenePool, sample_alpha

A = 3


@dataclass(frozen=True)
class AccuracyConfig:
    """The accuracy rule's settings (the ``[learn.accuracy]`` table; :mod:`torchnav.learn.rules.accuracy`). Payoffs are in
    steps (an action's extra steps to the goal beside the learned planner's action)."""

    prediction: str = setting("linear", choices=("linear", "constant"))
    """A gene's prediction: ``"linear"`` in the predicates of its condition (XCSF) or ``"constant"`` (XCS)."""
    beta: float = setting(0.2, gt=0, le=1)
    """Learning rate of the prediction (constant), error, action-set size and fitness."""
    eta: float = setting(0.2, gt=0, le=1)
    """Learning rate of a linear prediction (normalised LMS)."""
    inputs: str = setting("terms", choices=("terms", "all"))
    """A linear prediction's inputs: the predicates of the gene's own condition (``"terms"``) or every
    predicate (``"all"``, XCSF's usual form)."""
    eps0: float = setting(1.0, gt=0)
    """Error below which a gene is accurate (steps)."""
    alpha: float = setting(0.1, gt=0, le=1)
    """Accuracy ``kappa = alpha (error / eps0) ** -nu`` of an inaccurate gene."""
    nu: float = setting(5.0, gt=0)
    """The accuracy's power."""
    theta_ga: int = setting(25, ge=0)
    """An action set breeds when its genes' mean time since their last GA exceeds this many samples."""
    ga: bool = True
    """The niche GA (false: no GA; the ablation's "ga off")."""
    learn: bool = True
    """Prediction, error and fitness updates (false: frozen at their initial values; "prediction off")."""
    chi: float = setting(0.8, ge=0, le=1)
    """Probability that two parents cross over (uniform)."""
    sigma: float = setting(0.3, ge=0)
    """Gaussian mutation of a child's alpha, relative to its mean ``|alpha|``."""
    p_add_term: float = setting(0.2, ge=0, le=1)
    """Probability that a mutation adds a term."""
    p_drop_term: float = setting(0.2, ge=0, le=1)
    """Probability that a mutation drops a term (of a gene with more than one)."""
    mu_action: float = setting(0.05, ge=0, le=1)
    """Probability that a child's action mutates."""
    theta_sub: int = setting(20, ge=0)
    """A gene subsumes only with more experience than this."""
    subsume: bool = True
    """GA subsumption."""
    theta_del: int = setting(20, ge=0)
    """A gene's fitness counts in its deletion vote only with more experience than this."""
    delta: float = setting(0.1, ge=0, le=1)
    """Deletion: an experienced gene whose fitness per copy is below ``delta`` times the mean is voted off harder."""
    max_numerosity: int = setting(0, ge=0)
    """The population's size in copies (sum of numerosities); 0: the pool's slots (``learn.capacity``)."""
    covering: bool = True
    """Covering (false: "covering off"; an action no gene matches is then not in the prediction array)."""
    cover_terms: int = setting(2, ge=1)
    """Terms of a covering gene's condition."""
    cover_min: float = setting(0.5, gt=0, le=1)
    """A covering gene's terms are predicates with ``|x_i|`` at least this at the state covered."""
    p_init: float = 0.0
    """A covering gene's initial prediction (its first update replaces it: experience 1)."""
    f_init: float = setting(0.01, ge=0)
    """A covering gene's initial fitness."""
    confidence: float = setting(0.0, ge=0, finite=True)
    """A gene's doubt is this many times its error (``GenePool.doubt``): the prediction array leaves
    ``pi_L``'s action only for a predicted saving beyond the doubts of both (0: XCS's plain array)."""
    min_experience: int = setting(10, ge=0)
    """A gene acts (is in the active zone the prediction array reads) once it has been updated this often;
    younger genes learn and breed but do not act."""
    batch: int = setting(32, ge=1)
    """Samples per update (mini-batch)."""
    rounds: int = setting(0, ge=0)
    """DAgger rounds: generations 1 to ``rounds`` each first add samples from each pool's own episodes
    (:func:`torchnav.learn.forks.collect` with ``pool``), so that a pool learns what its actions cost in the
    states it leads the robot into, not only in ``pi_L``'s."""
    follow: float = setting(0.5, ge=0, le=1)
    """(rounds) the probability that a round's episodes take the pool's action at a step (else ``pi_L``'s)."""
    horizon: int = setting(800, ge=1)
    """(rounds) a round's episodes are sampled, and driven, for at most this many steps."""
    passes: int = setting(1, ge=1)
    """Passes over the samples per generation."""
    every: int = setting(50, ge=1)
    """(samples) one sampled state every this many steps of each training floor's episode (random phase)."""
    clip: float = setting(300.0, gt=0)
    """Payoffs are clipped to ``[-clip, clip]`` steps (a failed branch costs ``clip``)."""
    def __post_init__(self):
        check_fields(self, "learn.accuracy.")


# ------------------------------------------------------------------------------------ predictions
def match_degree(alpha: torch.Tensor, alive: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``[P, N, G]`` each live gene's match degree ``max(c, 0)`` at the states ``x [N, n]`` (``alpha
    [P, G, n]``, ``alive [P, G]``; ``c = alpha . x / ||alpha||_1``)."""
    l1 = alpha.abs().sum(-1).clamp(min=1e-12)  # [P, G]
    c = torch.einsum("nk,pgk->png", x.to(alpha.dtype), alpha) / l1[:, None, :]
    return torch.where(alive[:, None, :], c.clamp(min=0), torch.zeros_like(c))


def predictions(predict: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``[P, N, G]`` each gene's predicted payoff at the states ``x [N, n]`` (``predict [P, G, 1 + n]``:
    the constant term, then one coefficient per predicate)."""
    return predict[..., 0][:, None, :] + torch.einsum("nk,pgk->png", x.to(predict.dtype), predict[..., 1:])


def accuracy(error: torch.Tensor, cfg: AccuracyConfig) -> torch.Tensor:
    """XCS's accuracy ``kappa``: 1 below ``eps0``, ``alpha (error / eps0) ** -nu`` above (same shape)."""
    return torch.where(error < cfg.eps0, torch.ones_like(error),
                       cfg.alpha * (error.clamp(min=cfg.eps0) / cfg.eps0) ** -cfg.nu)


def _onehot(action: torch.Tensor, dtype) -> torch.Tensor:
    return torch.nn.functional.one_hot(action, A).to(dtype)  # [P, G, A]


def _per_set(value: torch.Tensor, hit: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """``[P, N, G]``: for each state and gene, the sum of ``value [P, G]`` over the genes of the gene's
    action set there (``hit [P, N, G]`` bool, ``action [P, G]``)."""
    oh = _onehot(action, value.dtype)
    per = torch.einsum("png,pga->pna", hit.to(value.dtype) * value[:, None, :], oh)  # [P, N, A]
    return torch.gather(per, 2, action[:, None, :].expand(-1, hit.shape[1], -1))


def gene_payoff(y: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """``[P, N, G]`` each gene's own action's payoff at each state (``y [N, 3]``, or ``[P, N, 3]`` each
    pool's own; ``action [P, G]``)."""
    P, G = action.shape
    y = y.to(torch.float32)
    y = y.expand(P, *y.shape) if y.ndim == 2 else y
    return torch.gather(y, 2, action[:, None, :].expand(P, y.shape[1], G))


# ------------------------------------------------------------------------------------------ update
def update(pool: GenePool, stats: GeneStats, x: torch.Tensor, y: torch.Tensor,
           cfg: AccuracyConfig) -> tuple[GenePool, GeneStats, dict]:
    """One update on a mini-batch (see the module doc): states ``x [N, n]``, payoffs ``y [N, 3]`` or each
    pool's own ``[P, N, 3]`` (steps, lower is better). Returns ``(pool, stats, info)``: the pool's
    ``predict`` and vote weight (= fitness) and the statistics ``prediction`` (the gene's mean prediction over the states it matched), ``error``,
    ``fitness``, ``experience``, ``niche`` (action-set size estimate); ``info`` has ``matched [P, N, G]
    bool`` and ``set_size [P, N, 3]`` (numerosity of each action set)."""
    linear = cfg.prediction == "linear"
    alpha, action, alive = pool.alpha, pool.action, pool.alive
    m = match_degree(alpha, alive, x)  # [P, N, G]
    hit = m > 0
    num = stats.numerosity.to(torch.float32)
    set_size = torch.einsum("png,pga->pna", hit.to(torch.float32) * num[:, None, :], _onehot(action, torch.float32))
    info = {"matched": hit, "set_size": set_size}
    if not cfg.learn:
        return pool, stats, info
    M = m.sum(1)  # [P, G]
    on = M > 0
    Ms = torch.where(on, M, torch.ones_like(M))
    exp = stats.experience + hit.sum(1)
    rate = torch.maximum(torch.full_like(M, cfg.beta), 1.0 / exp.clamp(min=1).to(torch.float32))
    yg = gene_payoff(y, action)  # [P, N, G]
    predict = pool.predict
    pred = predictions(predict, x)
    resid = m * (yg - pred)  # [P, N, G]
    if linear:
        xt = torch.cat([torch.ones(x.shape[0], 1, dtype=x.dtype, device=x.device), x], 1).to(torch.float32)  # [N, 1 + n]
        own = (alpha != 0) if cfg.inputs == "terms" else torch.ones_like(alpha, dtype=torch.bool)
        terms = torch.cat([torch.ones_like(alpha[..., :1], dtype=torch.bool), own], -1)  # [P, G, 1 + n]
        norm = torch.einsum("nk,pgk->png", xt * xt, terms.to(torch.float32))  # |x~|^2 over the gene's terms
        step = torch.einsum("png,nk->pgk", resid / norm, xt) * terms.to(torch.float32)
        eta = torch.maximum(torch.full_like(M, cfg.eta), 1.0 / exp.clamp(min=1).to(torch.float32))
        predict = predict + (eta / Ms)[..., None] * step
    else:
        bias = predict[..., 0] + rate * resid.sum(1) / Ms
        predict = torch.cat([bias[..., None], predict[..., 1:]], -1)
    predict = torch.where(on[..., None], predict, pool.predict)
    pred = predictions(predict, x)
    err_t = (m * (yg - pred).abs()).sum(1) / Ms
    error = torch.where(on, stats.error + rate * (err_t - stats.error), stats.error)
    size_t = (m * gather_size(set_size, action)).sum(1) / Ms
    niche = torch.where(on, stats.niche + rate * (size_t - stats.niche), stats.niche)
    kn = accuracy(error, cfg) * num
    rel = kn[:, None, :] / _per_set(kn, hit, action).clamp(min=1e-30)
    fit_t = (m * rel).sum(1) / Ms
    fitness = torch.where(on, stats.fitness + cfg.beta * (fit_t - stats.fitness), stats.fitness)
    mean_pred = torch.where(on, (m * pred).sum(1) / Ms, stats.prediction)
    stats = replace(stats, prediction=mean_pred, error=error, fitness=fitness, experience=exp, niche=niche)
    return replace(pool, predict=predict, weight=torch.where(alive, fitness, 0.0)), stats, info


def gather_size(set_size: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """``[P, N, G]`` the size of each gene's own action set at each state (``set_size [P, N, 3]``)."""
    return torch.gather(set_size, 2, action[:, None, :].expand(-1, set_size.shape[1], -1))


# ---------------------------------------------------------------------------------------- generality
def more_general(alpha: torch.Tensor, general: torch.Tensor, specific: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``[k] bool``: gene ``general[i]`` (rows of ``alpha [G, n]``) matches every state of ``x [N, n]``
    that ``specific[i]`` matches, and more states (or has the same alpha)."""
    alive = torch.ones(1, alpha.shape[0], dtype=torch.bool, device=alpha.device)
    hit = match_degree(alpha[None], alive, x)[0] > 0  # [N, G]
    hg, hs = hit[:, general], hit[:, specific]
    covers = (hg | ~hs).all(0)
    wider = hg.sum(0) > hs.sum(0)
    same = (alpha[general] == alpha[specific]).all(-1)
    return covers & (wider | same)


# -------------------------------------------------------------------------------------- population
def delete_one(pool: GenePool, stats: GeneStats, p: int, cfg: AccuracyConfig, generator: torch.Generator,
               protect: torch.Tensor | None = None) -> tuple[GenePool, GeneStats, int]:
    """Remove one copy from pool ``p`` by deletion vote (roulette with ``generator``): the vote is the
    action-set size estimate times the numerosity, times ``mean f / f`` for a gene with more than
    ``theta_del`` experience whose fitness per copy ``f`` is below ``delta`` times the population's mean.
    A gene of numerosity 1 dies (its slot is freed). ``protect [G] bool``: slots that may not be chosen.
    Returns ``(pool, stats, slot)``."""
    alive = pool.alive[p].clone()
    if protect is not None:
        alive &= ~protect
    num = stats.numerosity[p].to(torch.float64)
    fit = stats.fitness[p].to(torch.float64)
    per = fit / num.clamp(min=1)
    mean = (fit[alive].sum() / num[alive].sum().clamp(min=1)) if bool(alive.any()) else torch.tensor(0.0)
    vote = stats.niche[p].to(torch.float64).clamp(min=1) * num
    weak = (stats.experience[p] > cfg.theta_del) & (per < cfg.delta * mean)
    vote = torch.where(weak, vote * mean / per.clamp(min=1e-12), vote)
    vote = torch.where(alive, vote, torch.zeros_like(vote))
    if float(vote.sum()) <= 0:
        vote = alive.to(torch.float64)
    g = int(torch.multinomial(vote.cpu(), 1, generator=generator))
    if int(stats.numerosity[p, g]) > 1:
        n2 = stats.numerosity.clone()
        n2[p, g] -= 1
        return pool, replace(stats, numerosity=n2), g
    alive2 = pool.alive.clone()
    alive2[p, g] = False
    active2 = pool.active.clone()
    active2[p, g] = False
    alpha2 = pool.alpha.clone()
    alpha2[p, g] = 0
    weight2 = pool.weight.clone()
    weight2[p, g] = 0
    return replace(pool, alive=alive2, active=active2, alpha=alpha2, weight=weight2), stats, g


def population(stats: GeneStats, pool: GenePool, p: int) -> int:
    """Pool ``p``'s size in copies (the numerosities of its live genes)."""
    return int(stats.numerosity[p][pool.alive[p]].sum())


def insert(pool: GenePool, stats: GeneStats, p: int, alpha: torch.Tensor, action: int, predict: torch.Tensor,
           error: float, fitness: float, niche: float, t: int, cfg: AccuracyConfig, generator: torch.Generator,
           protect: torch.Tensor | None = None) -> tuple[GenePool, GeneStats, str]:
    """Put one new gene (``alpha [n]``, ``action``, ``predict [1 + n]`` and its statistics) into pool
    ``p``: an identical live gene (same alpha and action) takes it as one more copy; otherwise a free slot,
    deleting by vote first while the population is full (:func:`delete_one`). Returns ``(pool, stats,
    how)``, ``how`` one of ``"merged"``, ``"inserted"``."""
    cap = cfg.max_numerosity or pool.shape[1]
    same = pool.alive[p] & (pool.action[p] == action) & (pool.alpha[p] == alpha).all(-1)
    if bool(same.any()):
        g = int(same.nonzero()[0])
        n2 = stats.numerosity.clone()
        n2[p, g] += 1
        stats = replace(stats, numerosity=n2)
        while population(stats, pool, p) > cap:
            pool, stats, _ = delete_one(pool, stats, p, cfg, generator, protect)
        return pool, stats, "merged"
    while population(stats, pool, p) >= cap or bool(pool.alive[p].all()):
        pool, stats, _ = delete_one(pool, stats, p, cfg, generator, protect)
    g = int((~pool.alive[p]).nonzero()[0])

    def put(t_, v):
        out = t_.clone()
        out[p, g] = v
        return out

    pool = replace(pool, alpha=put(pool.alpha, alpha), action=put(pool.action, action), alive=put(pool.alive, True),
                   active=put(pool.active, True), weight=put(pool.weight, fitness), predict=put(pool.predict, predict))
    stats = replace(stats, prediction=put(stats.prediction, float(predict[0])), error=put(stats.error, error),
                    fitness=put(stats.fitness, fitness), experience=put(stats.experience, 0),
                    numerosity=put(stats.numerosity, 1), niche=put(stats.niche, niche), last_ga=put(stats.last_ga, t),
                    age=put(stats.age, 0), strength=put(stats.strength, 0.0))
    return pool, stats, "inserted"


def cover(pool: GenePool, stats: GeneStats, x: torch.Tensor, t: int, cfg: AccuracyConfig,
          generator: torch.Generator, allowed: torch.Tensor | None = None) -> tuple[GenePool, GeneStats, int]:
    """Covering: for each pool, state of ``x [N, n]`` and action that no live gene of the pool matches there, a
    gene of that action with ``cover_terms`` terms ``sign(x_i)`` on predicates drawn at random among those
    with ``|x_i| >= cover_min`` (the largest ``|x_i|`` where none reaches it; ``allowed [n] bool``: the
    predicates it may use), prediction ``p_init``, fitness ``f_init``. States in order; a state covered
    once is not covered again by a later copy of the same state. Returns ``(pool, stats, genes added)``."""
    P, G, n = pool.shape
    added = 0
    allowed = torch.ones(n, dtype=torch.bool) if allowed is None else allowed.cpu()
    xc = x.cpu()
    for p in range(P):
        for i in range(x.shape[0]):
            hit = match_degree(pool.alpha[p : p + 1], pool.alive[p : p + 1], x[i : i + 1])[0, 0] > 0  # [G]
            have = torch.zeros(A, dtype=torch.bool)
            have[pool.action[p][hit].cpu()] = True
            for a in (~have).nonzero().flatten().tolist():
                row = xc[i]
                strong = allowed & (row.abs() >= cfg.cover_min)
                if not bool(strong.any()):
                    strong = allowed & (row.abs() == row[allowed].abs().max()) & (row != 0)
                if not bool(strong.any()):
                    continue
                cand = strong.nonzero().flatten()
                keys = torch.rand(len(cand), generator=generator)
                pick = cand[keys.topk(min(cfg.cover_terms, len(cand))).indices]
                alpha = torch.zeros(n)
                alpha[pick] = torch.sign(row[pick])
                predict = torch.zeros(1 + n)
                predict[0] = cfg.p_init
                size = float(stats.niche[p][pool.alive[p] & (pool.action[p] == a)].mean()) \
                    if bool((pool.alive[p] & (pool.action[p] == a)).any()) else 1.0
                pool, stats, _ = insert(pool, stats, p, alpha.to(pool.device), a, predict.to(pool.device), 0.0,
                                        cfg.f_init, size, t, cfg, generator)
                added += 1
    return pool, stats, added


def _mutate(alpha: torch.Tensor, action: int, cfg: AccuracyConfig, generator: torch.Generator,
            allowed: torch.Tensor | None) -> tuple[torch.Tensor, int]:
    """A child's mutation (``alpha [n]`` on the CPU): Gaussian noise on its terms with a new term
    (probability ``p_add_term``; :func:`~torchnav.learn.genetic.mutate_alpha`), a dropped term
    (``p_drop_term``) and an action mutation (``mu_action``)."""
    n = alpha.shape[0]
    noise = torch.randn(1, n, generator=generator) * cfg.sigma
    add = sample_alpha(generator, 1, n, 1, allowed) * (torch.rand(1, generator=generator) < cfg.p_add_term)
    child = mutate_alpha(alpha[None], noise, add)[0]
    nz = child.nonzero().flatten()
    if len(nz) > 1 and float(torch.rand(1, generator=generator)) < cfg.p_drop_term:
        child = child.clone()
        child[nz[int(torch.randint(len(nz), (1,), generator=generator))]] = 0
    if float(torch.rand(1, generator=generator)) < cfg.mu_action:
        action = (action + int(torch.randint(1, A, (1,), generator=generator))) % A
    return child, action


def niche_ga(pool: GenePool, stats: GeneStats, x: torch.Tensor, matched: torch.Tensor, t: int, cfg: AccuracyConfig,
             generator: torch.Generator, allowed: torch.Tensor | None = None, reference: torch.Tensor | None = None):
    """The GA in action sets: in each pool, for each action, the first state of the batch (``x [N, n]``,
    ``matched [P, N, G]``) whose action set's numerosity-weighted mean time since the last GA exceeds
    ``theta_ga`` (``t`` the sample clock) breeds two children there (see the module doc); the set's
    genes' GA time becomes ``t``. ``reference [N', n]``: the states on which generality is measured for
    subsumption (default ``x``). Returns ``(pool, stats, {"ga": events, "subsumed": children folded,
    "born": children inserted})``."""
    counts = {"ga": 0, "subsumed": 0, "born": 0}
    if not cfg.ga:
        return pool, stats, counts
    reference = x if reference is None else reference
    P = pool.shape[0]
    for p in range(P):
        for a in range(A):
            sets = matched[p] & (pool.action[p] == a)[None, :] & pool.alive[p][None, :]  # [N, G]
            num = stats.numerosity[p].to(torch.float64)
            for i in range(sets.shape[0]):
                s = sets[i]
                if not bool(s.any()):
                    continue
                ts = float((stats.last_ga[p][s].to(torch.float64) * num[s]).sum() / num[s].sum())
                if t - ts > cfg.theta_ga:
                    pool, stats, c = _breed(pool, stats, p, s, reference, t, cfg, generator, allowed)
                    for k in counts:
                        counts[k] += c[k]
                    break
    return pool, stats, counts


def _breed(pool, stats, p, s, reference, t, cfg, generator, allowed):
    """Two children of pool ``p``'s action set ``s [G] bool`` (see :func:`niche_ga`)."""
    counts = {"ga": 1, "subsumed": 0, "born": 0}
    lg = stats.last_ga.clone()
    lg[p][s] = t
    stats = replace(stats, last_ga=lg)
    members = s.nonzero().flatten()
    fit = stats.fitness[p, members].to(torch.float64).clamp(min=0).cpu()
    if float(fit.sum()) <= 0:
        fit = torch.ones_like(fit)
    par = members[torch.multinomial(fit, 2, replacement=True, generator=generator).to(members.device)]
    pa, pb = int(par[0]), int(par[1])
    alpha = pool.alpha[p].cpu()
    ca, cb = alpha[pa].clone(), alpha[pb].clone()
    crossed = float(torch.rand(1, generator=generator)) < cfg.chi
    if crossed:
        mask = torch.rand(1, alpha.shape[1], generator=generator) < 0.5
        ca, cb = crossover_alpha(ca[None], cb[None], mask)[0], crossover_alpha(cb[None], ca[None], mask)[0]
    pred = pool.predict[p].cpu()
    err, fitv, niche = stats.error[p].cpu(), stats.fitness[p].cpu(), stats.niche[p].cpu()
    for child, parent in ((ca, pa), (cb, pb)):
        child, act = _mutate(child, int(pool.action[p, parent]), cfg, generator, allowed)
        if crossed:
            cpred, cerr, cfit = (pred[pa] + pred[pb]) / 2, float(err[pa] + err[pb]) / 2, float(fitv[pa] + fitv[pb]) / 2
        else:
            cpred, cerr, cfit = pred[parent].clone(), float(err[parent]), float(fitv[parent])
        if cfg.inputs == "terms":  # no weight off its terms
            cpred = cpred * torch.cat([torch.ones(1, dtype=torch.bool), child != 0]).to(cpred.dtype)
        if cfg.subsume and act == int(pool.action[p, parent]):
            host = None
            for q in (pa, pb):
                if (int(stats.experience[p, q]) > cfg.theta_sub and float(stats.error[p, q]) < cfg.eps0
                        and int(pool.action[p, q]) == act and bool(pool.alive[p, q])):
                    both = torch.stack([pool.alpha[p, q].cpu(), child])
                    if bool(more_general(both, torch.tensor([0]), torch.tensor([1]), reference.cpu())[0]):
                        host = q
                        break
            if host is not None:
                n2 = stats.numerosity.clone()
                n2[p, host] += 1
                stats = replace(stats, numerosity=n2)
                cap = cfg.max_numerosity or pool.shape[1]
                while population(stats, pool, p) > cap:
                    pool, stats, _ = delete_one(pool, stats, p, cfg, generator)
                counts["subsumed"] += 1
                continue
        pool, stats, how = insert(pool, stats, p, child.to(pool.device), act, cpred.to(pool.device), cerr,
                                  0.1 * cfit, float(niche[parent]), t, cfg, generator)
        counts["born"] += how == "inserted"
    return pool, stats, counts


# ------------------------------------------------------------------------------------------ the rule
class AccuracyRule(LearningRule):
    """The accuracy rule (the module doc). It learns from forked samples, by :meth:`learn`, not inside
    learning episodes: the trainer collects them (:mod:`torchnav.learn.forks`) and hands them over."""

    name = "accuracy"
    learns_in_episodes = False  # it learns from samples (:meth:`learn_each`), not in learning episodes

    def __init__(self, cfg):
        super().__init__(cfg)
        self.acc = cfg.accuracy

    def init_stats(self, pool: GenePool, age: torch.Tensor | int = 0) -> GeneStats:
        """Seeds start as covering genes do: prediction ``p_init`` (their predictions start at 0), error
        0, fitness ``f_init``, numerosity 1."""
        st = GeneStats.of_pool(pool, age)
        alive = pool.alive
        return replace(st, fitness=torch.where(alive, torch.full_like(st.fitness, self.acc.f_init), st.fitness))

    def zones(self, learner: LearnerState, keep) -> LearnerState:
        """The live genes with at least ``min_experience`` updates act (the others learn and breed)."""
        pool = learner.pool
        return learner.replace(pool=replace(pool, active=pool.alive & (learner.stats.experience[:, : pool.shape[1]]
                                                                       >= self.acc.min_experience)))

    def _episodes_only(self, *_, **__):
        raise ConfigError("learn.rule", "the accuracy rule learns from forked samples (torchnav.learn.forks), not "
                          "in learning episodes: train it with the Trainer or AccuracyRule.learn")

    shares = payoff = update = _episodes_only

    def parent_weight(self, learner: LearnerState, p: int) -> torch.Tensor:
        return learner.stats.dense("fitness")[p]

    def free_slots(self, learner: LearnerState, p: int, k: int) -> torch.Tensor:
        return torch.nonzero(~learner.pool.alive[p]).flatten()[:k]

    def newborn(self, learner: LearnerState, slots: torch.Tensor) -> LearnerState:
        st = learner.stats.born(slots, 0.0)
        return learner.replace(stats=replace(st, fitness=torch.where(slots, torch.full_like(st.fitness, self.acc.f_init),
                                                                     st.fitness)))

    def learn(self, learner: LearnerState, x: torch.Tensor, y: torch.Tensor, generator: torch.Generator,
              clock: int = 0, allowed: torch.Tensor | None = None, order: torch.Tensor | None = None):
        """One pass over the samples ``x [N, n]``, ``y [P, N, 3]`` (each pool's payoffs) in mini-batches of
        ``batch`` (``order [N]``: the order; default a permutation drawn from ``generator``): covering,
        the update, the niche GA. ``clock``: the sample clock at the start. Returns ``(learner, counts)``
        with the pass's totals (``covered``, ``ga``, ``subsumed``, ``born``) and the mean action-set
        size."""
        cfg = self.acc
        pool, stats = learner.pool, learner.stats
        if pool.predict is None:
            pool = replace(pool, predict=torch.zeros(*pool.shape[:2], 1 + pool.shape[2], device=pool.device))
        pool = replace(pool, doubt=None)  # set again from the errors at the end of the pass
        N = x.shape[0]
        order = torch.randperm(N, generator=generator) if order is None else order
        counts = {"covered": 0, "ga": 0, "subsumed": 0, "born": 0, "set_size": 0.0}
        sizes = []
        for k in range(0, N, cfg.batch):
            idx = order[k : k + cfg.batch].to(x.device)
            xb = x[idx]
            t = clock + k + len(idx)
            if cfg.covering:
                pool, stats, c = cover(pool, stats, xb, t, cfg, generator, allowed)
                counts["covered"] += c
            pool, stats, info = update(pool, stats, xb, y[:, idx], cfg)
            sz = info["set_size"]
            sizes.append(float(sz[sz > 0].mean()) if bool((sz > 0).any()) else 0.0)
            pool, stats, c = niche_ga(pool, stats, xb, info["matched"], t, cfg, generator, allowed, reference=x)
            for key in ("ga", "subsumed", "born"):
                counts[key] += c[key]
        counts["set_size"] = sum(sizes) / max(1, len(sizes))
        pool = replace(pool, weight=torch.where(pool.alive, stats.fitness, 0.0),
                       doubt=torch.where(pool.alive, cfg.confidence * stats.error, 0.0) if cfg.confidence else None)
        return self.zones(learner.replace(pool=pool, stats=stats), None), counts


    def learn_each(self, learner: LearnerState, xs: list, ys: list, generator: torch.Generator, clock: int = 0,
                   allowed: torch.Tensor | None = None):
        """:meth:`learn` for each pool on its own samples: ``xs[p] [N_p, n]``, ``ys[p] [N_p, 3]``. Returns
        ``(learner, [counts per pool])``."""
        pool, stats = learner.pool, learner.stats
        if pool.predict is None:
            pool = replace(pool, predict=torch.zeros(*pool.shape[:2], 1 + pool.shape[2], device=pool.device))
        pool = replace(pool, doubt=None)
        counts = []
        for p in range(pool.shape[0]):
            sp, ss = _slice(pool, stats, p)
            one, c = self.learn(LearnerState(sp, ss), xs[p], ys[p][None], generator, clock, allowed)
            pool, stats = _put_slice(pool, stats, p, replace(one.pool, doubt=None), one.stats)
            counts.append(c)
        cfg = self.acc
        pool = replace(pool, weight=torch.where(pool.alive, stats.fitness, 0.0),
                       doubt=torch.where(pool.alive, cfg.confidence * stats.error, 0.0) if cfg.confidence else None)
        return self.zones(learner.replace(pool=pool, stats=stats), None), counts


def _slice(pool: GenePool, stats: GeneStats, p: int):
    sl = slice(p, p + 1)
    sp = replace(pool, **{k: getattr(pool, k)[sl] for k in pool.tensors()})
    ss = GeneStats(**{k: getattr(stats, k)[sl] for k in stats.__dataclass_fields__ if k != "G"}, G=stats.G)
    return sp, ss


def _put_slice(pool, stats, p, sp, ss):
    def put(a, b):
        out = a.clone()
        out[p] = b[0]
        return out

    pool = replace(pool, **{k: put(getattr(pool, k), getattr(sp, k))
                            for k in pool.tensors()})
    stats = replace(stats, **{k: put(getattr(stats, k), getattr(ss, k)) for k in stats.__dataclass_fields__ if k != "G"})
    return pool, stats


__all__ = ["AccuracyConfig", "AccuracyRule", "accuracy", "cover", "delete_one", "gene_payoff", "insert",
           "match_degree", "more_general", "niche_ga", "predictions", "update"]
