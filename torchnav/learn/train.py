"""The trainer: generations of batched learning episodes, the length test of new covering genes, the
genetic operators, frozen evaluation (best pool kept), logging and checkpoints (docs/model.md, section 6).

A generation is one episode in every training domain for every pool (:mod:`torchnav.learn.episode`).
In ``batch`` mode all ``P x D`` robots run as one batch (pool-major: robots ``p*D .. p*D + D - 1``
belong to pool ``p``) and each step's credit is summed over the pool's robots; in ``sequential`` mode
the domains run one after another in a random order (the paper's schedule), ``P`` robots at a time.
:meth:`Trainer.train_generation` reads as those stages in order.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import torch

from torchnav.errors import ConfigError
from torchnav.learn.config import TrainConfig, from_dict, to_dict
from torchnav.learn.covering import CoverLedger, accept_covers, add_covers, frozen_zone, seed_margin_alpha
from torchnav.learn.episode import EpisodeResult, EpisodeStats, learner_of, learning_episode
from torchnav.learn.forks import Samples, collect
from torchnav.learn.genetic import evolve
from torchnav.learn.prior import train_prior
from torchnav.learn.prior_quality import prior_quality, quality_snapshots
from torchnav.learn.rules import make_rule
from torchnav.learn.state import GeneStats, LearnerState
from torchnav.learn.runs import CHECKPOINT, CKPT_FORMAT, CKPT_VERSION, check_resumable, load_checkpoint, load_prior_weights
from torchnav.files import atomic_save
from torchnav.policy.genes import GenePool, empty_keyed, empty_pool, pool_from_state_dict, seed_naive, seed_prior, set_pool_slice
from torchnav.policy.keys import view_hash_map
from torchnav.policy.predicates import keyed_columns
from torchnav.policy.rollout import evaluate_pools, pool_major
from torchnav.report.tblog import RunLogger
from torchnav.world.env import make_world, resolve_device
from torchnav.world.metrics import domain_results, summarize
from torchnav.world.sets import load_sets


#: the naive seeds' tie-break margin in a pool seeded with the learned planner (and no covering learner,
#: which sets its own): they vote ``(1 - m) / (1 + 3 m) = 0.83`` against the planner seeds' 1
PRIOR_SEED_MARGIN = 0.05


def initial_learner(cfg: TrainConfig, pset, device) -> LearnerState:
    """The learner a run starts with: :func:`initial_pool`, its rule's statistics (the seeds mature: age
    ``min_life``) and, with the covering learner, an empty ledger."""
    pool = initial_pool(cfg, pset, device)
    return learner_of(pool, make_rule(cfg.learn), age=cfg.learn.min_life)


def initial_pool(cfg: TrainConfig, pset, device) -> GenePool:
    """``P`` pools with the 3 naive genes (active, weight ``w_seed``) where the pool asks for them;
    with the covering learner (``learn.cover``), the seeds carry the tie-break margin and each pool gets an
    empty keyed block of ``learn.cover.capacity`` slots. Pools with ``seed_prior`` also get the 3
    learned-planner genes in slots 3..5 (:func:`~torchnav.policy.genes.seed_prior`)."""
    lc = cfg.learn
    P, G = len(cfg.pools), lc.capacity
    pool = seed_naive(empty_pool(P, G, pset.spec(), device), pset.names, weight=lc.w_seed)
    if any(p.seed_prior for p in cfg.pools):
        pool = seed_prior(pool, pset.names, [p.seed_prior for p in cfg.pools], weight=lc.w_seed)
        if lc.cover is None:  # pi_L wins where it and pi_0 disagree (the naive seeds vote below 1)
            pool = replace(pool, alpha=seed_margin_alpha(pool.alpha, pset.names, PRIOR_SEED_MARGIN))
    keep = torch.tensor([p.seed_naive for p in cfg.pools], device=device)[:, None]
    alive = pool.alive & keep
    alpha, keyed = pool.alpha, None
    if lc.cover is not None:
        if lc.cover.seed_margin:
            alpha = seed_margin_alpha(pool.alpha, pset.names, lc.cover.seed_margin)
        keyed = empty_keyed(P, lc.cover.capacity, keyed_columns(pset), device)
    return replace(pool, alive=alive, active=pool.active & keep,
                   alpha=torch.where(alive[..., None], alpha, 0.0), keyed=keyed)


@dataclass
class Generation:
    """One generation's learning episodes, gathered over the batch or the sequential domains: the
    learning-episode ``results`` (one :func:`~torchnav.world.metrics.domain_results` record per robot,
    pool-major), ``stats`` (:class:`EpisodeStats`), ``path0`` (each pool's path on domain 0) and
    ``robot_steps``."""

    results: list
    stats: EpisodeStats
    path0: list
    robot_steps: int


class Trainer:
    """Owns a run: its domains, predicate set, pools, the covering learner's ledger, RNG, history, logger
    and checkpoints.

    ``Trainer(cfg, run_dir).train()`` runs every remaining generation; ``train_generation()`` runs one.
    Use ``Trainer.resume(run_dir)`` to continue from ``run_dir/checkpoint.pt``.
    """

    def __init__(self, cfg: TrainConfig, run_dir=None, log: bool = True, progress: bool = False):
        self.cfg = cfg
        self.device = resolve_device(cfg.device)
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.train_domains, self.heldout_domains, self.shape = load_sets(cfg.train_domains, cfg.heldout_domains)
        self.pset = cfg.predicate_set(self.shape)
        self.allowed = self.pset.family_mask(cfg.learn.gene_families)
        self.generator = torch.Generator().manual_seed(cfg.seed)
        self.rule = make_rule(cfg.learn)
        self.learner = initial_learner(cfg, self.pset, self.device)
        P, D = len(cfg.pools), len(self.train_domains)
        self.generation = 0
        self.history: list[dict] = []
        # the best frozen pool so far, per pool (lowest frozen mean cost on the training domains at an
        # evaluation): its genes, and {"generation", "mean_cost", "success_rate"} per pool
        self.best_pool: GenePool | None = None
        self.best_stats: GeneStats | None = None  # the best pools' learning statistics (for elitist)
        self.best: list[dict | None] = [None] * P
        # the covering learner's length test: the best accepted episode length per pool and training domain
        self.best_len = torch.full((P, D), float("inf"), dtype=torch.float64)
        self.progress = progress
        self._logger = None
        self._log = log and self.run_dir is not None
        self.world = make_world(pool_major(self.train_domains, P), cfg.env, self.device, shape=self.shape)
        self._views = None  # keys.view_hash_map of self.world, computed on first use
        # the learned family's network: trained (or loaded from prior.load) before the first generation
        self.prior_ready = self.pset.family("prior") is None
        self.prior_scores = None  # the prior's last scores on held-out floors (a PriorQuality), once it trained here
        # the config as a TensorBoard HParams session (``runs/<name>/hparams``); a sweep trial writes
        # its own, with its final costs, instead
        self.log_hparams = True
        # the accuracy rule's forked samples (torchnav.learn.forks), collected before its first generation
        self.samples = None

    # -------------------------------------------------------------------------------- the learner
    @property
    def pool(self) -> GenePool:
        """The pools as they are now (``self.learner.pool``); set by hand (a notebook, a test), it keeps
        the learner's statistics as they are."""
        return self.learner.pool

    @pool.setter
    def pool(self, pool: GenePool) -> None:
        self.learner = self.learner.replace(pool=pool)

    @property
    def ledger(self):
        """The covering learner's ledger (``self.learner.ledger``; None without keyed genes)."""
        return self.learner.ledger

    @property
    def gene_stats(self) -> GeneStats:
        """The learning rule's per-gene statistics (``self.learner.stats``)."""
        return self.learner.stats

    # ---------------------------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        return {
            "format": CKPT_FORMAT,
            "version": CKPT_VERSION,
            "config": to_dict(self.cfg),
            "generation": self.generation,
            "pool": self.pool.state_dict(),
            "gene_stats": self.gene_stats.state_dict(),
            "cover_ledger": None if self.ledger is None else self.ledger.state_dict(),
            "rng": self.generator.get_state(),
            "history": self.history,
            "best_pool": None if self.best_pool is None else self.best_pool.state_dict(),
            "best_stats": None if self.best_stats is None else self.best_stats.state_dict(),
            "best": self.best,
            "best_len": self.best_len.clone(),
            "prior": None if self.pset.family("prior") is None else self.pset.family("prior").state_dict(),
            "prior_ready": self.prior_ready,
            "samples": None if self.samples is None else [S.state_dict() for S in self.samples],
        }

    def save_checkpoint(self) -> Path:
        """Write ``run_dir/checkpoint.pt`` atomically (temp file + rename)."""
        return atomic_save(self.state_dict(), self.run_dir / CHECKPOINT)

    @classmethod
    def resume(cls, run_dir, cfg: TrainConfig | None = None, log: bool = True, progress: bool = False) -> "Trainer":
        """Continue a run. ``cfg`` (if given) must equal the saved config except ``generations``."""
        run_dir = Path(run_dir)
        source = str(run_dir)
        ck = load_checkpoint(run_dir / CHECKPOINT if run_dir.is_dir() else run_dir)
        saved = from_dict(ck["config"], source=source)
        cfg = saved if cfg is None else check_resumable(cfg, saved, run_dir, free=("generations",))
        tr = cls(cfg, run_dir if run_dir.is_dir() else run_dir.parent, log=log, progress=progress)
        pool = pool_from_state_dict(ck["pool"], source=source)
        tr.pset.check_spec(pool.spec, source=source)
        pool = pool.to(tr.device)
        if (ck["cover_ledger"] is None) != (pool.keyed is None):
            raise ConfigError("cover_ledger", "does not match the checkpoint's pool (a keyed block needs its ledger)", source)
        ledger = None
        if ck["cover_ledger"] is not None:
            ledger = CoverLedger.from_state_dict(ck["cover_ledger"], pool.keyed, source).to(tr.device)
        tr.learner = LearnerState(pool, GeneStats.from_state_dict(ck["gene_stats"], pool, source), ledger)
        tr.generator.set_state(ck["rng"])
        tr.generation = int(ck["generation"])
        tr.history = list(ck["history"])
        if ck["best_pool"] is not None:
            tr.best_pool = pool_from_state_dict(ck["best_pool"], source=source).to(tr.device)
            tr.best_stats = GeneStats.from_state_dict(ck["best_stats"], tr.best_pool, source)
            tr.best = list(ck["best"])
        tr.best_len = ck["best_len"].clone()
        if ck.get("prior") is not None:
            load_prior_weights(tr.pset, ck["prior"], source)
            tr.prior_ready = bool(ck.get("prior_ready", True))
        if ck.get("samples") is not None:
            tr.samples = [Samples.from_state_dict(sd, source) for sd in ck["samples"]]
        return tr

    # -------------------------------------------------------------------------------- learned prior
    def fit_prior(self) -> None:
        """Train the learned family's network on ``[prior.domains]`` (:func:`torchnav.learn.prior.train_prior`;
        TensorBoard ``prior/loss``, ``prior/snapshots``, ``prior/seconds``), or copy it from the run named
        by ``prior.load``; then checkpoint, so a resumed run does not train it again."""
        if self.prior_ready:
            return
        pc = self.cfg.prior
        fam = self.pset.family("prior")
        t0 = time.perf_counter()
        if pc.load:
            ck = load_checkpoint(Path(pc.load) / CHECKPOINT if Path(pc.load).is_dir() else pc.load)
            if ck.get("prior") is None:
                raise ConfigError("prior.load", f"{pc.load} holds no trained prior (expected a run trained with a "
                                  "[prior] table)")
            load_prior_weights(self.pset, ck["prior"], pc.load)
        else:
            log = None
            if self.logger is not None:
                log = lambda tag, v, k: self.logger.writer.add_scalar(tag, v, k)  # noqa: E731
            model = train_prior(pc, self.cfg.env, self.device, log=log, on_epoch=self._prior_monitor())
            fam.model.load_state_dict(model.state_dict())
        fam.model.eval()
        if self.logger is not None:
            self.logger.writer.add_scalar("prior/seconds", time.perf_counter() - t0, 0)
            self.logger.flush()
        self.prior_ready = True
        if self.run_dir is not None:
            self.save_checkpoint()

    def _prior_monitor(self):
        """The ``on_epoch`` of :func:`train_prior`: the prior scored on the first ``prior.monitor`` held-out
        domains (:func:`~torchnav.learn.prior_quality.prior_quality`), logged (scalars and images) and kept
        in :attr:`prior_scores` for ``torchnav train`` to print; None where there is nothing to score."""
        doms = self.heldout_domains[: self.cfg.prior.monitor]
        if not doms:
            return None
        data = quality_snapshots(doms, self.cfg.env, device=self.device)
        if not len(data):
            return None
        k = int((data.robot == 0).nonzero()[:, 0][(data.robot == 0).sum() // 2])  # floor 0, mid-episode

        def on_epoch(model, epoch):
            self.prior_scores = prior_quality(model, data)
            if self.logger is not None:
                mem, goal, size = data.memory[k:k + 1].to(self.device), data.world.goal[:1], data.world.size[:1]
                q = model.occupancy(mem, goal, size)[0].cpu().numpy()
                H, W = (int(x) for x in data.world.size[0])
                example = {"memory": data.memory[k, :H, :W].numpy(), "q": q[:H, :W],
                           "true": data.world.occupied[0, :H, :W].cpu().numpy()}
                self.logger.log_prior_quality(self.prior_scores, example, epoch)

        return on_epoch

    # ------------------------------------------------------------------------------------- training
    @property
    def logger(self) -> RunLogger | None:
        if self._logger is None and self._log:
            self._logger = RunLogger(self.run_dir, purge_step=self.generation if self.generation else None)
            if self.generation == 0:
                self._logger.log_config(to_dict(self.cfg), hparams=self.log_hparams)
        return self._logger

    def train_generation(self) -> dict:
        """One generation: learning episodes on every training domain (with the length test of new
        covering genes), its metrics, the genetic operators, the frozen evaluations due, logging and the
        checkpoint. Returns the generation's metrics (also appended to :attr:`history`)."""
        self.fit_prior()
        if not self.rule.learns_in_episodes:
            return self.train_sampled_generation()
        start = self.evaluate_start() if self.cfg.elitist and self.best_pool is None else None
        t0 = time.perf_counter()
        gen = self.run_episodes()
        metrics = self.generation_metrics(gen, time.perf_counter() - t0)
        if start is not None:
            for name, r in start.items():
                metrics["pools"][name]["start"] = r
        self.learner, _ = evolve(self.learner, self.cfg.learn, self.generator, self.allowed, self.rule)
        paths = self.evaluate_frozen(metrics)
        self.log(metrics, paths)
        return self._end_generation(metrics)

    def _end_generation(self, metrics: dict) -> dict:
        """The generation done: counted, in the history, checkpointed and the events flushed."""
        self.generation += 1
        self.history.append(metrics)
        if self.run_dir is not None:
            self.save_checkpoint()
        if self.logger is not None:
            self.logger.flush()
        return metrics

    def collect_samples(self) -> None:
        """The accuracy rule's samples, one :class:`~torchnav.learn.forks.Samples` per pool: at the start,
        ``pi_L``'s (:func:`torchnav.learn.forks.collect` on the training floors, one state every
        ``learn.accuracy.every`` steps, shared by every pool); in generations 1 to ``learn.accuracy.rounds``
        each pool adds those of its own episodes (a DAgger round). Checkpointed with the run."""
        acc, g, P = self.rule.acc, self.generation, len(self.cfg.pools)
        if self.samples is not None and not 1 <= g <= acc.rounds:
            return
        t0 = time.perf_counter()
        if self.samples is None:
            first = collect(self.train_domains, self.pset, self.cfg.env, acc.every, self.generator, self.device,
                            self.shape)
            self.samples = [first] * P
        else:
            pool = self.pool
            for p in range(P):
                one = replace(pool, **{k: getattr(pool, k)[p : p + 1] for k in pool.tensors()})
                new = collect(self.train_domains, self.pset, self.cfg.env, acc.every, self.generator, self.device,
                              self.shape, pool=one, follow=acc.follow, horizon=acc.horizon)
                self.samples[p] = Samples.cat([self.samples[p], new])
        if self.logger is not None:
            for spec, S in zip(self.cfg.pools, self.samples):
                self.logger.writer.add_scalar(f"accuracy/samples/{spec.name}", len(S), g)
            self.logger.writer.add_scalar("accuracy/collect_seconds", time.perf_counter() - t0, g)

    def train_sampled_generation(self) -> dict:
        """A generation of a rule that learns from samples (the accuracy rule): its samples (collected first,
        and again in a DAgger round), its passes over them, then the pools frozen on the training floors
        (the generation's costs; the best pool kept, as for every rule), the held-out floors when due,
        logging and the checkpoint."""
        cfg, g = self.cfg, self.generation
        t0 = time.perf_counter()
        self.collect_samples()
        collect_s = time.perf_counter() - t0
        acc = self.rule.acc
        xs = [S.x.to(self.device) for S in self.samples]
        ys = [S.payoff(spec.potential, acc.clip).to(self.device) for S, spec in zip(self.samples, cfg.pools)]
        counts = [{} for _ in cfg.pools]
        clock = g * acc.passes * max(len(S) for S in self.samples)
        for k in range(acc.passes):
            self.learner, cs = self.rule.learn_each(self.learner, xs, ys, self.generator, clock=clock, allowed=self.allowed)
            clock += max(len(S) for S in self.samples)
            counts = [{key: tot.get(key, 0) + v for key, v in c.items()} for tot, c in zip(counts, cs)]
        for c in counts:
            c["set_size"] = c.get("set_size", 0.0) / acc.passes
        learn_s = time.perf_counter() - t0 - collect_s
        D = len(self.train_domains)
        held = bool(cfg.eval_every) and bool(self.heldout_domains) and (g + 1) % cfg.eval_every == 0
        doms = self.train_domains + (self.heldout_domains if held else [])
        res = evaluate_pools(self.pset, self.pool, doms, cfg.env, cfg.learn.fusion, self.device)
        metrics = {"generation": g, "robot_steps": 0, "robot_steps_per_s": 0.0, "seconds": time.perf_counter() - t0,
                   "collect_seconds": collect_s, "learn_seconds": learn_s,
                   "samples": sum(len(S) for S in self.samples), "pools": {}}
        st = self.gene_stats
        for p, spec in enumerate(cfg.pools):
            rs = res[p]["domains"]
            alive = self.pool.alive[p]
            m = metrics["pools"][spec.name] = {
                **summarize(rs[:D]), "costs": [r["cost"] for r in rs[:D]],
                "live": int(alive.sum()), "active": int(self.pool.active[p].sum()), "M": 0,
                "credit_pos": 0.0, "credit_neg": 0.0,
                "deviations": sum(r["deviations"] for r in rs[:D]),
                "deviation_rate": sum(r["deviations"] for r in rs[:D]) / max(1, sum(r["length"] for r in rs[:D])),
                "left_pi_L": sum(r["left_pi_L"] for r in rs[:D]) / max(1, sum(r["length"] for r in rs[:D])),
                "left_for": self._left_for(rs[:D]),
                "samples": len(self.samples[p]),
                "accuracy": {**counts[p],
                             "error": float(st.error[p][alive].mean()) if bool(alive.any()) else 0.0,
                             "numerosity": int(st.numerosity[p][alive].sum())},
            }
            m["frozen"] = dict(summarize(rs[:D]), costs=m["costs"])
            self._keep_if_best(p, m["frozen"])
            m["best"] = dict(self.best[p])
            if held:
                m["heldout"] = summarize(rs[D:])
        if self.logger is not None:
            self.log(metrics, None)
            self.logger.log_accuracy(metrics, self.pool, st, [s.name for s in cfg.pools])
        return self._end_generation(metrics)

    def _left_for(self, records: list) -> dict:
        """``{plan: share of steps}``: how often the pool left ``pi_L`` for each portfolio plan's action."""
        plans = self.pset.family("prior").portfolio
        steps = max(1, sum(r["length"] for r in records))
        if not plans or not records or "left_for" not in records[0]:
            return {}
        return {plan: sum(r["left_for"][k] for r in records) / steps for k, plan in enumerate(plans)}

    def run_episodes(self) -> Generation:
        """The generation's learning episodes: all domains as one batch, or one after another."""
        cfg, g = self.cfg, self.generation
        P, D = len(cfg.pools), len(self.train_domains)
        stats = EpisodeStats.zeros(P)
        cut = self.pool.keyed is not None  # the length test: a longer test episode can no longer pass
        if cfg.mode == "batch":
            if self._views is None and cut:
                self._views = view_hash_map(self.world)  # the same world every generation: hash it once
            ep = learning_episode(self.world, self.pset, self.learner, cfg, g,
                                  max_len=self.best_len.reshape(-1) if cut else None, views=self._views)
            results = domain_results(self.world, ep.state)
            self.absorb(ep, results, list(range(D)), stats)
            return Generation(results, stats, ep.path0, int(ep.state.steps.sum()))
        results, robot_steps, path0 = [None] * (P * D), 0, None
        for i in torch.randperm(D, generator=self.generator).tolist():
            world = make_world(pool_major([self.train_domains[i]], P), cfg.env, self.device, shape=self.shape)
            ep = learning_episode(world, self.pset, self.learner, cfg, g, domains=torch.tensor([i]),
                                  max_len=self.best_len[:, i].clone() if cut else None)
            res_i = domain_results(world, ep.state)
            self.absorb(ep, res_i, [i], stats)
            for p, r in enumerate(res_i):
                results[p * D + i] = r
            robot_steps += int(ep.state.steps.sum())
            path0 = ep.path0 if i == 0 else path0
        return Generation(results, stats, path0, robot_steps)

    def absorb(self, ep: EpisodeResult, results: list, doms: list[int], stats: EpisodeStats) -> None:
        """Take an episode's learner and counts; with the covering learner, run the length test on the
        domains ``doms`` that just ran, then add the episode's proposals of the domains that passed (the
        others were made in a context that is gone)."""
        self.learner = ep.learner
        stats.add(ep.stats)
        if self.pool.keyed is None:
            return
        g, P = self.generation, len(self.cfg.pools)
        lengths = {(p, d): results[p * len(doms) + j]["length"] for p in range(P) for j, d in enumerate(doms)}
        kg, ledger, self.best_len, acc, rej, passed = accept_covers(self.pool.keyed, self.ledger, g, lengths, self.best_len)
        learner = self.learner.replace(pool=replace(self.pool, keyed=kg), ledger=ledger)
        stats.cover_accepted += acc.cpu()
        stats.cover_rejected += rej.cpu()
        for p in range(P):
            new = [x for x in ep.proposals if x.pool == p and passed.get((p, x.domain), True)]
            if new:
                learner, added, full = add_covers(learner, self.cfg.learn.cover, new, test_gen=g + 1, min_idle=ep.steps + 1)
                stats.covered[p] += added
                stats.cover_skipped[p] += full
        kg = learner.pool.keyed
        self.learner = learner.replace(pool=replace(learner.pool, keyed=replace(kg, active=frozen_zone(kg, learner.ledger))))

    def generation_metrics(self, gen: Generation, seconds: float) -> dict:
        """The history record of a generation's learning episodes (per pool: costs, zones, credit,
        deviations from pi_0, covering counts)."""
        cfg, g, D = self.cfg, self.generation, len(self.train_domains)
        st = gen.stats
        metrics = {"generation": g, "robot_steps": gen.robot_steps, "robot_steps_per_s": gen.robot_steps / seconds,
                   "seconds": seconds, "pools": {}}
        for p, spec in enumerate(cfg.pools):
            res = gen.results[p * D : (p + 1) * D]
            m = metrics["pools"][spec.name] = {
                **summarize(res),
                "costs": [r["cost"] for r in res],
                "live": int(self.pool.alive[p].sum()),
                "active": int(self.pool.active[p].sum()),
                "M": spec.delay(g),
                "credit_pos": float(st.credit_pos[p]),
                "credit_neg": float(st.credit_neg[p]),
                "deviations": int(st.deviations[p]),
                "deviation_rate": int(st.deviations[p]) / max(1, sum(r["length"] for r in res)),
                "path0": gen.path0[p],
            }
            if self.pool.keyed is not None:
                m["covering_genes"] = int(self.pool.keyed.alive[p].sum())
                for k in ("covered", "cover_skipped", "cover_looped", "cover_accepted", "cover_rejected"):
                    m[k] = int(getattr(st, k)[p])
        return metrics

    def evaluate_frozen(self, metrics: dict) -> dict | None:
        """The frozen pool (as checkpointed: no learning, weights and zones fixed) on the training domains
        every ``frozen_every`` generations (the best one kept; with ``elitist``, a pool worse than its
        best goes back to it: ``reverted``) and on the held-out domains every ``eval_every`` (one batch
        when both are due; a resumed run evaluates at the same generations). Adds ``frozen``, ``best``,
        ``reverted`` (with ``elitist``) and ``heldout`` to ``metrics``; returns the paths of the first 3
        training domains when the paths figure is due in the same batch, else None."""
        cfg, g, D = self.cfg, self.generation, len(self.train_domains)
        do_frozen = bool(cfg.frozen_every) and (g + 1) % cfg.frozen_every == 0
        do_held = bool(cfg.eval_every) and bool(self.heldout_domains) and (g + 1) % cfg.eval_every == 0
        doms = (self.train_domains if do_frozen else []) + (self.heldout_domains if do_held else [])
        if not doms:
            return None
        record = do_frozen and self._paths_due()
        res = self.evaluate(doms, record=record)
        for p, spec in enumerate(cfg.pools):
            rs = res[spec.name]["domains"]
            m = metrics["pools"][spec.name]
            if do_frozen:
                m["frozen"] = dict(summarize(rs[:D]), costs=[r["cost"] for r in rs[:D]])
                self._keep_if_best(p, m["frozen"])
                m["best"] = dict(self.best[p])
                if cfg.elitist:
                    m["reverted"] = m["frozen"]["mean_cost"] > self.best[p]["mean_cost"]
                    if m["reverted"]:  # back to the best pool: this pool's changes since then made it worse
                        self.learner = LearnerState(set_pool_slice(self.pool, p, self.best_pool),
                                                    self.gene_stats.set_pool_slice(p, self.best_stats), self.ledger)
            if do_held:
                m["heldout"] = summarize(rs[D:] if do_frozen else rs)
        if not record:
            return None
        n = min(3, D)
        return {k: {"domains": r["domains"][:n], "trajectory": r["trajectory"][:, :n]} for k, r in res.items()}

    def evaluate_start(self) -> dict:
        """An ``elitist`` run's first step: the initial pool, frozen, on the training domains, kept as every
        pool's best (``generation`` -1), so that no pool can end worse there than it began. Returns
        ``{pool name: summary}`` (recorded as ``start`` in generation 0's metrics)."""
        res = self.evaluate(self.train_domains)
        out = {}
        for p, spec in enumerate(self.cfg.pools):
            s = res[spec.name]["summary"]
            self.best[p] = {"generation": -1, "mean_cost": s["mean_cost"], "success_rate": s["success_rate"]}
            out[spec.name] = dict(s)
        self.best_pool, self.best_stats = self.pool, self.gene_stats
        return out

    def _keep_if_best(self, p: int, frozen: dict) -> None:
        b = self.best[p]
        if b is None or frozen["mean_cost"] < b["mean_cost"]:
            self.best[p] = {"generation": self.generation, "mean_cost": frozen["mean_cost"],
                            "success_rate": frozen["success_rate"]}
            self.best_pool = set_pool_slice(self.pool if self.best_pool is None else self.best_pool, p, self.pool)
            self.best_stats = (self.gene_stats if self.best_stats is None else self.best_stats).set_pool_slice(p, self.gene_stats)

    def _paths_due(self) -> bool:
        return self.logger is not None and bool(self.cfg.paths_every) and (self.generation + 1) % self.cfg.paths_every == 0

    def log(self, metrics: dict, paths: dict | None) -> None:
        """TensorBoard: the generation's scalars, histograms and genes, and the paths figure when due."""
        if self.logger is None:
            return
        self.logger.log_generation(metrics, self.pool, self.pset.names, [s.name for s in self.cfg.pools],
                                   [d.name for d in self.train_domains], age=self.gene_stats.age, stats=self.gene_stats)
        if self._paths_due():
            self.logger.log_paths(self.train_domains[:3], paths or self.evaluate(self.train_domains[:3], record=True),
                                  self.generation)

    def train(self, callback=None) -> list[dict]:
        """Run the remaining generations; ``callback(metrics)`` after each."""
        self.fit_prior()
        while self.generation < self.cfg.generations:
            m = self.train_generation()
            if callback is not None:
                callback(m)
        if self._logger is not None:
            self._logger.close()
        return self.history

    def evaluate(self, domains, fusion: str | None = None, record: bool = False, best: bool = False) -> dict:
        """Evaluate every pool, frozen (no learning), on ``domains``: ``{pool name: {"summary", "domains"}}``
        (and ``"trajectory"`` with ``record``); ``best``: the best frozen pools (:attr:`best_pool`) instead
        of the last. Larger maps as in :func:`~torchnav.policy.rollout.evaluate_pools`."""
        if best and self.best_pool is None:
            raise ConfigError("--best", "this run has no evaluated pool yet (frozen_every = 0 or no generation done)")
        pool = self.best_pool if best else self.pool
        res = evaluate_pools(self.pset, pool, domains, self.cfg.env, fusion or self.cfg.learn.fusion, self.device, record)
        return {spec.name: r for spec, r in zip(self.cfg.pools, res)}


__all__ = ["Generation", "Trainer", "initial_learner", "initial_pool"]
