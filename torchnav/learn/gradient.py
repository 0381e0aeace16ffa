"""Gradient-tuned alpha: a differentiable relaxation of the vote rule, tuned on the true-map regret.

The GA of :mod:`torchnav.learn.genetic` moves ``alpha`` only by random mutation and crossover. This module
tunes ``alpha`` by gradient descent instead, in the spirit of the supervised potential: at a state
``s`` the supervised reward of action ``a`` is ``dC_a = (rho(s) - rho(s'_a)) / rho(s0)``, so the
*regret* ``rho(s'_a) - min_a' rho(s'_a')`` (in actions, ``[B, 3]``, :func:`action_regret`) says how many
steps ``a`` wastes on the true map. The policy is relaxed to a softmax over a soft version of pi_2's
scores (:func:`soft_vote`), and ``alpha`` minimises the expected regret over the states the hard
policy visits (:func:`expected_regret`, :func:`tune_alpha`). Rounds alternate rolling out the *hard*
policy and tuning on everything collected so far (DAgger, Ross et al. 2011), so the data follows the
states the tuned policy actually reaches, including the loops a stateless policy can fall into.

Pieces, each callable alone: :func:`soft_vote`, :func:`pool_conditions`, :func:`action_regret`,
:func:`collect` (-> :class:`Samples`), :func:`expected_regret`, :func:`tune_alpha`,
:func:`tuning_pool`, and the loop :class:`Tuner` (``torchnav tune``), which logs to TensorBoard.

Only the columns of the predicate families in :attr:`TuneConfig.families` are collected (a ``paper``
set on 100 x 100 maps has ~10^4 vision columns per state; the heuristic families have a dozen), so
every gene that is tuned or that votes must have its ``alpha`` inside those columns.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import torch

from torchnav.errors import ConfigError
from torchnav.files import atomic_save, atomic_write_json
from torchnav.learn.config import TuneConfig, from_dict, to_dict
from torchnav.learn.credit import field_at
from torchnav.learn.runs import TUNE_CHECKPOINT, TUNE_FORMAT, check_resumable, load_tune_checkpoint
from torchnav.policy.fusion import A
from torchnav.policy.genes import GenePool, describe, empty_pool, pool_from_state_dict, sample_alpha, save_pool, seed_naive
from torchnav.policy.rollout import Rollout, pool_major, rollout_pool
from torchnav.world.env import make_world, next_states, resolve_device
from torchnav.world.metrics import domain_results, summarize
from torchnav.world.sets import load_sets

NO_VOTE = -1.0  # the soft score of an action nobody votes for: below every real vote (c > 0)


# --------------------------------------------------------------------------------------------------
# the relaxation
# --------------------------------------------------------------------------------------------------
def soft_vote(c: torch.Tensor, weight: torch.Tensor, action: torch.Tensor, active: torch.Tensor, tau: float) -> torch.Tensor:
    """Differentiable pi_2: ``log p [P, S, A]`` from conditions ``c [P, S, G]`` and ``[P, G]`` genes.

    pi_2's score of action ``a`` is the ``w``-weighted mean of ``c_g`` over active genes of action ``a``
    with ``c_g > 0``; with no positive vote at all it goes forward. Here:

    - the hard gate ``[c_g > 0]`` becomes ``sigmoid(c_g / tau)``, except that a gene with ``c_g = 0``
      exactly (all its predicates at 0, e.g. "unknown") has gate 0, as in pi_2;
    - every action has a virtual voter of weight ``1e-6`` so the mean is always defined: it votes
      :data:`NO_VOTE` (-1) for turns and 0 for forward, so an action nobody votes for scores about -1,
      and with no vote at all forward scores highest (pi_2's fallback);
    - the action is drawn from ``softmax(score / tau)``.

    As ``tau -> 0`` the most likely action is pi_2's wherever pi_2's scores have no near-tie (pi_2 gives
    exact ties to the lowest action); tested, including ``c = 0`` and no-vote cases. At a moderate
    ``tau`` genes with ``c < 0`` still pull their action's mean down a little: that is the price of a
    gradient for them.
    """
    onehot = torch.nn.functional.one_hot(action, A).to(c.dtype) * active[..., None].to(c.dtype)  # [P, G, A]
    gate = torch.where(c != 0, torch.sigmoid(c / tau), torch.zeros_like(c))
    wg = weight[:, None, :].to(c.dtype) * gate  # [P, S, G]
    eps = 1e-6
    virtual = torch.full((A,), NO_VOTE, dtype=c.dtype, device=c.device)
    virtual[0] = 0.0  # forward: pi_2's no-vote fallback
    num = torch.einsum("psg,pga->psa", wg * c, onehot) + eps * virtual
    den = torch.einsum("psg,pga->psa", wg, onehot) + eps
    return torch.log_softmax((num / den) / tau, dim=-1)


def pool_conditions(alpha: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``c [P, S, G] = (b . alpha_g) / ||alpha_g||_1`` for predicate rows ``b [P, S, k]`` and
    ``alpha [P, G, k]`` (a zero row gives ``c = 0``)."""
    l1 = alpha.abs().sum(-1).clamp(min=1e-12)  # [P, G]
    return torch.einsum("psk,pgk->psg", b, alpha) / l1[:, None, :]


# --------------------------------------------------------------------------------------------------
# the targets
# --------------------------------------------------------------------------------------------------
def action_regret(world, pos: torch.Tensor, heading: torch.Tensor) -> torch.Tensor:
    """``[B, 3] float32`` the true-map regret of forward, left, right at ``(pos [B, 2], heading [B])``:
    ``rho(s'_a) - min_a' rho(s'_a')``, with ``rho`` the state distance to the goal (docs/model.md, section 2). The best
    action has regret 0 and leads to ``rho(s) - 1``, so off the goal the supervised reward of action
    ``a`` is ``beta * (1 - regret_a) / rho(s0)``."""
    p3, h3 = next_states(world, pos, heading)
    td = world.true_dist
    rho = torch.stack([field_at(td, p3[:, a], h3[:, a]) for a in range(A)], 1).to(pos.device)
    return (rho - rho.min(1, keepdim=True).values).float()


# --------------------------------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------------------------------
@dataclass
class Samples:
    """States visited by ``P`` pools' hard policies, for tuning.

    Attributes:
        b: list of ``P`` tensors ``[S_p, k] float32``, the collected predicate columns at each state.
        regret: list of ``P`` tensors ``[S_p, 3] float32`` (:func:`action_regret`).
        columns: ``[k] int64`` the columns of the full predicate vector that ``b`` holds.
        taken: list of ``P`` tensors ``[S_p] int64``, the action the hard policy took (or None).
    """

    b: list
    regret: list
    columns: torch.Tensor
    taken: list | None = None

    def __len__(self) -> int:
        return sum(int(x.shape[0]) for x in self.b)

    def hard_regret(self) -> list[float]:
        """Per pool, the mean regret of the actions the hard policy took (its excess actions per step)."""
        if self.taken is None:
            raise ValueError("these samples did not record the actions taken")
        return [float(r.gather(1, t[:, None]).mean()) if len(t) else 0.0 for r, t in zip(self.regret, self.taken)]

    def extend(self, other: "Samples", max_samples: int) -> "Samples":
        """Both sets, per pool, keeping the newest ``max_samples`` rows."""
        if not torch.equal(self.columns, other.columns):
            raise ValueError("samples over different predicate columns")
        if len(self.b) != len(other.b):
            raise ValueError(f"samples of {len(self.b)} and {len(other.b)} pools")
        cat = lambda xs, ys: [torch.cat([x, y])[-max_samples:] for x, y in zip(xs, ys)]  # noqa: E731
        taken = cat(self.taken, other.taken) if self.taken is not None and other.taken is not None else None
        return Samples(cat(self.b, other.b), cat(self.regret, other.regret), self.columns, taken)


def family_columns(pset, families) -> torch.Tensor:
    """``[k] int64`` the columns of ``pset`` that belong to ``families`` (unknown names are an error)."""
    mask = pset.family_mask(tuple(families), "tune.families")
    if mask is None:
        raise ConfigError("tune.families", "must name at least one predicate family")
    return torch.nonzero(mask).flatten()


def partial_predicates(pset, obs, families) -> torch.Tensor:
    """``[B, k] float32`` only the families' columns of ``pset(obs)``, in the order of
    :func:`family_columns` (the other families are not computed)."""
    B = obs.memory.shape[0]
    parts = []
    for key, fam in pset.families.items():
        if key in families:
            out = torch.empty((B, fam.n), dtype=torch.float32, device=obs.memory.device)
            fam.write(obs, out)
            parts.append(out)
    return torch.cat(parts, 1)


def collect(world, pset, pool: GenePool, families, fusion: str = "vote"):
    """Roll ``pool``'s hard policy (``B = P * R`` robots, pool-major) to the end and record every live
    robot's state. Returns ``(Samples, final State, deviations [P] int64)``, ``deviations`` counting the
    steps whose action differed from pi_0."""
    families = tuple(families)
    cols = family_columns(pset, families)
    ro = Rollout(world, pset, pool, fusion)
    P, R = pool.shape[0], ro.R
    bs, rs, owner, acts = [], [], [], []
    dev = torch.zeros(P, dtype=torch.int64)
    pidx = torch.arange(world.batch_size) // R
    while not bool(ro.state.done.all()):
        obs, _, actions, _ = ro.decide()
        live = (~ro.state.done).cpu()
        b = partial_predicates(pset, obs, families).cpu()
        reg = action_regret(world, ro.state.pos, ro.state.heading).cpu()
        bs.append(b[live])
        rs.append(reg[live])
        owner.append(pidx[live])
        acts.append(actions.cpu()[live])
        dev += torch.bincount(pidx[live & (actions.cpu() != obs.naive.cpu())], minlength=P)
        ro.advance(actions)
    b, r, o, t = torch.cat(bs), torch.cat(rs), torch.cat(owner), torch.cat(acts)
    per = lambda x: [x[o == p] for p in range(P)]  # noqa: E731
    return Samples(per(b), per(r), cols, per(t)), ro.state, dev


# --------------------------------------------------------------------------------------------------
# tuning
# --------------------------------------------------------------------------------------------------
def expected_regret(alpha: torch.Tensor, pool: GenePool, b: torch.Tensor, regret: torch.Tensor, tau: float) -> torch.Tensor:
    """``[P]`` mean over states of ``sum_a p_a regret_a`` under :func:`soft_vote`, for ``alpha [P, G, k]``
    (the pool's alpha restricted to the collected columns), ``b [P, S, k]``, ``regret [P, S, 3]``."""
    c = pool_conditions(alpha, b)
    logp = soft_vote(c, pool.weight, pool.action, pool.active & pool.alive, tau)
    return (logp.exp() * regret).sum(-1).mean(-1)


def check_columns(pool: GenePool, columns: torch.Tensor) -> None:
    """Raise ConfigError if an alive gene of ``pool`` (``alpha [P, G, n]``) has a nonzero alpha outside
    ``columns [k] int64`` (its condition would need predicates that were not collected)."""
    outside = torch.ones(pool.alpha.shape[-1], dtype=torch.bool, device=pool.device)
    outside[columns.to(pool.device)] = False
    bad = pool.alive & (pool.alpha[..., outside] != 0).any(-1)
    if bool(bad.any()):
        p, g = [int(x) for x in torch.nonzero(bad)[0]]
        raise ConfigError("tune.families", f"gene {g} of pool {p} uses predicates outside the tuned families "
                          "(expected every alive gene inside them; the naive seeds need 'naive')")


def tune_alpha(pool: GenePool, samples: Samples, steps: int, lr: float, tau: float, tunable: torch.Tensor | None = None):
    """Adam on the collected columns of ``alpha`` of the ``tunable [P, G] bool`` genes (default: every
    alive gene) to minimise :func:`expected_regret`. Pools are tuned independently (the loss is their
    sum). Returns ``(new pool, losses [steps + 1, P])``; weights, actions and zones are unchanged."""
    check_columns(pool, samples.columns)
    cols = samples.columns.to(pool.device)
    tunable = pool.alive if tunable is None else tunable & pool.alive
    S = max(1, max(int(x.shape[0]) for x in samples.b))
    P, G, _ = pool.shape
    k = len(cols)
    # pad pools to a common S; padded rows have zero regret, so they add nothing but a scale
    b = torch.zeros(P, S, k, device=pool.device)
    reg = torch.zeros(P, S, A, device=pool.device)
    scale = torch.zeros(P, device=pool.device)
    for p in range(P):
        n = int(samples.b[p].shape[0])
        b[p, :n], reg[p, :n] = samples.b[p].to(pool.device), samples.regret[p].to(pool.device)
        scale[p] = S / max(n, 1)
    theta0 = pool.alpha[..., cols].detach()
    theta = theta0.clone().requires_grad_(True)
    opt = torch.optim.Adam([theta], lr=lr)
    mask = tunable[..., None].to(theta.dtype)
    losses = []
    for i in range(steps + 1):
        full = theta * mask + theta0 * (1 - mask)
        loss = expected_regret(full, pool, b, reg, tau) * scale
        losses.append(loss.detach().cpu())
        if i == steps:
            break
        opt.zero_grad()
        loss.sum().backward()
        opt.step()
    new = pool.alpha.clone()
    new[..., cols] = (theta * mask + theta0 * (1 - mask)).detach()
    dead = tunable & (new.abs().sum(-1) == 0)  # never leave a live gene with ||alpha||_1 = 0
    new = torch.where(dead[..., None], pool.alpha, new)
    return replace(pool, alpha=new), torch.stack(losses)


def tuning_pool(pset, P: int, cfg: TuneConfig, w_seed: float, generator: torch.Generator, device="cpu") -> GenePool:
    """``P`` pools of the 3 naive seeds plus ``extra_per_action`` genes per action (``G = 3 + 3 *
    extra_per_action``; ``alpha [P, G, n]``, ``action / weight [P, G]``), every gene alive and active;
    see :attr:`TuneConfig.extra_per_action`. The hard policy of the result is pi_0."""
    E = cfg.extra_per_action
    G = 3 + A * E
    pool = seed_naive(empty_pool(P, G, pset.spec(), device), pset.names, weight=w_seed)
    if E:
        allowed = pset.family_mask(cfg.families, "tune.families")
        alpha = pool.alpha.clone()
        noise = sample_alpha(generator, P * A * E, pset.n, cfg.n_terms, allowed).view(P, A * E, -1).to(device)
        noise = cfg.init_scale * noise / noise.abs().sum(-1, keepdim=True)
        acts = torch.arange(A, device=device).repeat_interleave(E)
        alpha[:, 3:] = pool.alpha[:, acts] + noise  # the seed of the gene's action + small terms
        action = pool.action.clone()
        action[:, 3:] = acts
        weight = pool.weight.clone()
        weight[:, 3:] = cfg.w_extra
        ones = torch.ones_like(pool.alive)
        pool = replace(pool, alpha=alpha, action=action, weight=weight, alive=ones, active=ones)
    return pool


class Tuner:
    """The DAgger loop of ``torchnav tune`` over a run file's domains, env, predicates and pools.

    Every pool of the run file gets its own tuning pool (its own random extra genes); the potential of
    a pool spec does not matter here (the target is always the true-map regret). ``Tuner(cfg,
    run_dir).run()`` writes ``runs/<name>/pool.pt`` (the round with the lowest training cost so far, all
    pools), ``history.json`` and TensorBoard events (``tune/loss/<pool>``, ``tune/cost/<pool>``,
    ``tune/heldout/<pool>``, ``tune/success/<pool>``, ``tune/deviation_rate/<pool>``,
    ``tune/hard_regret/<pool>`` (mean regret of the actions taken: the hard policy's excess actions per
    step, which the relaxed ``tune/loss`` only approximates), ``tune/samples/<pool>``, text
    ``genes/<pool>`` (the pool each round evaluates)). History entries carry the same numbers.

    After every round the three files and ``tune-checkpoint.pt`` (:data:`~torchnav.learn.runs.TUNE_CHECKPOINT`:
    the round, the tuned and best pools, the collected samples, the history) are written atomically;
    ``Tuner.resume(run_dir)`` continues to exactly the result of an uninterrupted run.
    """

    def __init__(self, cfg, run_dir=None):
        if cfg.learn.fusion != "vote":
            raise ConfigError("learn.fusion", f"the tuner relaxes pi_2 and needs 'vote', got {cfg.learn.fusion!r}")
        self.cfg, self.tc = cfg, cfg.tune
        self.device = resolve_device(cfg.device)
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.train_domains, self.heldout_domains, self.shape = load_sets(cfg.train_domains, cfg.heldout_domains)
        self.pset = cfg.predicate_set(self.shape)
        self.P = len(cfg.pools)
        self.generator = torch.Generator().manual_seed(cfg.seed)
        self.pool = tuning_pool(self.pset, self.P, self.tc, cfg.learn.w_seed, self.generator, self.device)
        check_columns(self.pool, family_columns(self.pset, self.tc.families))  # before any file is written
        self.world = make_world(pool_major(self.train_domains, self.P), cfg.env, self.device, shape=self.shape)
        self.heldout_world = (make_world(pool_major(self.heldout_domains, self.P), cfg.env, self.device, shape=self.shape)
                              if self.heldout_domains else None)
        self.history: list[dict] = []
        self.round = 0  # the next round to run
        self.data: Samples | None = None  # everything collected so far
        self.best, self.best_cost = self.pool, [float("inf")] * self.P

    # ---------------------------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        d = self.data
        data = None if d is None else {"b": d.b, "regret": d.regret, "columns": d.columns, "taken": d.taken}
        return {"format": TUNE_FORMAT, "version": 1, "round": self.round, "pool": self.pool.state_dict(),
                "best_pool": self.best.state_dict(), "best_cost": list(self.best_cost), "data": data,
                "history": self.history, "config": to_dict(self.cfg), "rng": self.generator.get_state()}

    def save_checkpoint(self) -> Path:
        """Write ``run_dir/tune-checkpoint.pt`` atomically (temp file + rename)."""
        return atomic_save(self.state_dict(), self.run_dir / TUNE_CHECKPOINT)

    @classmethod
    def resume(cls, run_dir, cfg=None) -> "Tuner":
        """Continue the run in ``run_dir`` from its ``tune-checkpoint.pt``. ``cfg`` (if given) must
        equal the saved config (``tune.rounds`` too: the last round is not tuned, so a finished run
        cannot be extended to the result of a longer one)."""
        run_dir = Path(run_dir)
        ck = load_tune_checkpoint(run_dir)
        saved = from_dict(ck["config"], source=str(run_dir))
        cfg = saved if cfg is None else check_resumable(cfg, saved, run_dir)
        tuner = cls(cfg, run_dir)
        load = lambda key: pool_from_state_dict(ck[key], source=str(run_dir)).to(tuner.device)  # noqa: E731
        tuner.pool, tuner.best, tuner.best_cost = load("pool"), load("best_pool"), list(ck["best_cost"])
        tuner.generator.set_state(ck["rng"])
        tuner.round, tuner.history = int(ck["round"]), list(ck["history"])
        d = ck["data"]
        tuner.data = None if d is None else Samples(d["b"], d["regret"], d["columns"], d["taken"])
        return tuner

    def _save(self) -> None:
        """``pool.pt`` (the best round so far), ``history.json`` and the checkpoint, each atomically."""
        save_pool(self.best, self.run_dir / "pool.pt")
        atomic_write_json(self.history, self.run_dir / "history.json")
        self.save_checkpoint()

    # ------------------------------------------------------------------------------------- tuning
    def _costs(self, world, state, D):
        res = domain_results(world, state)
        return [summarize(res[p * D : (p + 1) * D]) for p in range(self.P)]

    def run(self, callback=None) -> list[dict]:
        """Rounds ``self.round .. rounds`` (0 for a new tuner): round ``r`` evaluates the pool tuned ``r``
        times (round 0 = the initial pool) and, except after the last, tunes it again on everything
        collected. With a run folder every round ends with :meth:`_save`, before ``callback``."""
        tc, D = self.tc, len(self.train_domains)
        names = [s.name for s in self.cfg.pools]
        writer = None
        if self.run_dir is not None:
            from torch.utils.tensorboard import SummaryWriter

            # on resume, events at or after the resumed round are dropped (a crash between logging and saving)
            writer = SummaryWriter(log_dir=str(self.run_dir), purge_step=self.round or None)
            atomic_write_json(to_dict(self.cfg), self.run_dir / "config.json")
        tunable = self.pool.alive.clone()
        if not tc.tune_seeds:
            tunable[:, :3] = False
        for r in range(self.round, tc.rounds + 1):
            t0 = time.perf_counter()
            samples, state, dev = collect(self.world, self.pset, self.pool, tc.families, self.cfg.learn.fusion)
            train = self._costs(self.world, state, D)
            held = None
            if self.heldout_world is not None:
                hstate, _ = rollout_pool(self.heldout_world, self.pset, self.pool, self.cfg.learn.fusion)
                held = self._costs(self.heldout_world, hstate, len(self.heldout_domains))
            steps = [int(x.shape[0]) for x in samples.b]
            hard = samples.hard_regret()
            evaluated = self.pool  # the pool this round's numbers describe
            for p in range(self.P):
                if train[p]["mean_cost"] < self.best_cost[p]:
                    self.best_cost[p] = train[p]["mean_cost"]
                    self.best = replace(self.best, alpha=_set_pool(self.best.alpha, p, evaluated.alpha))
            self.data = samples if self.data is None else self.data.extend(samples, tc.max_samples)
            losses = None
            if r < tc.rounds:
                self.pool, losses = tune_alpha(self.pool, self.data, tc.steps, tc.lr, tc.tau, tunable)
            m = {"round": r, "seconds": time.perf_counter() - t0, "robot_steps": sum(steps), "pools": {}}
            for p, name in enumerate(names):
                m["pools"][name] = {
                    **train[p],
                    "deviation_rate": int(dev[p]) / max(1, steps[p]),
                    "hard_regret": hard[p],
                    "samples": int(self.data.b[p].shape[0]),
                    "loss_start": float(losses[0, p]) if losses is not None else None,
                    "loss_end": float(losses[-1, p]) if losses is not None else None,
                }
                if held is not None:
                    m["pools"][name]["heldout"] = held[p]
                if writer is not None:
                    s = m["pools"][name]
                    writer.add_scalar(f"tune/cost/{name}", s["mean_cost"], r)
                    writer.add_scalar(f"tune/success/{name}", s["success_rate"], r)
                    writer.add_scalar(f"tune/deviation_rate/{name}", s["deviation_rate"], r)
                    writer.add_scalar(f"tune/hard_regret/{name}", s["hard_regret"], r)
                    writer.add_scalar(f"tune/samples/{name}", s["samples"], r)
                    if losses is not None:
                        writer.add_scalar(f"tune/loss/{name}", s["loss_end"], r)
                    if held is not None:
                        writer.add_scalar(f"tune/heldout/{name}", held[p]["mean_cost"], r)
                    writer.add_text(f"genes/{name}", "    " + describe(evaluated, self.pset.names, k=12, p=p).replace("\n", "\n    "), r)
            self.history.append(m)
            self.round = r + 1
            if writer is not None:
                writer.flush()
                self._save()
            if callback is not None:
                callback(m)
        if writer is not None:
            self._save()  # also when there was no round left to run
            writer.close()
        return self.history


def _set_pool(dst: torch.Tensor, p: int, src: torch.Tensor) -> torch.Tensor:
    out = dst.clone()
    out[p] = src[p]
    return out
