"""The trainer: generations of batched learning episodes, genetic operators, evaluation, logging and
checkpoints (docs/model.md, section 6).

A generation is one episode in every training domain for every pool. In ``batch`` mode all
``P x D`` robots run as one batch (pool-major: robots ``p*D .. p*D + D - 1`` belong to pool ``p``)
and each step's credit is summed over the pool's robots; in ``sequential`` mode the domains run one
after another in a random order (the paper's schedule), ``P`` robots at a time.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import torch

from torchnav.errors import ConfigError
from torchnav.learn.config import TrainConfig, from_dict, to_dict
from torchnav.learn.credit import RetroBuffer, blocked_charge, credit, delta_cost, field_at, max_shares, vote_shares
from torchnav.learn.genetic import apply_death, evolve, select_zones
from torchnav.learn.runs import CHECKPOINT, CKPT_FORMAT, load_checkpoint
from torchnav.policy.genes import GenePool, atomic_save, empty_pool, pool_from_state_dict, seed_naive
from torchnav.policy.rollout import Rollout, evaluate_pools, pool_major
from torchnav.world.env import World, make_world, resolve_device
from torchnav.world.metrics import domain_results, summarize
from torchnav.world.sets import load_sets


def initial_pool(cfg: TrainConfig, pset, device) -> GenePool:
    """``P`` pools with the 3 naive genes (mature, active, weight ``w_seed``) where the pool asks for them."""
    P, G = len(cfg.pools), cfg.learn.capacity
    pool = seed_naive(empty_pool(P, G, pset.spec(), device), pset.names, weight=cfg.learn.w_seed)
    keep = torch.tensor([p.seed_naive for p in cfg.pools], device=device)[:, None]
    alive = pool.alive & keep
    return replace(
        pool,
        alive=alive,
        active=pool.active & keep,
        age=torch.where(alive, cfg.learn.min_life, 0),
        alpha=torch.where(alive[..., None], pool.alpha, 0.0),
    )


def seed_mask(cfg: TrainConfig, device="cpu", G: int | None = None) -> torch.Tensor:
    """``[P, G] bool`` the slots of the 3 naive seed genes: slots 0..2 of every pool that is seeded
    (:func:`initial_pool` puts them there; with ``learn.keep_seeds`` they never leave)."""
    P, G = len(cfg.pools), (cfg.learn.capacity if G is None else G)
    m = torch.zeros(P, G, dtype=torch.bool, device=device)
    m[:, :3] = torch.tensor([p.seed_naive for p in cfg.pools], device=device)[:, None]
    return m


def learning_episode(world: World, pset, pool: GenePool, cfg: TrainConfig, generation: int):
    """One learning episode for every robot of ``world`` (``B = P * R``, pool-major).

    The pool's weights, ages, zones and deaths change at every step, in this order: each step's credit
    ``R = beta * dC`` (summed over the pool's robots; a step that left the state unchanged gets
    ``dC = -learn.blocked_cost / rho(s0)``), then ageing, then death at ``w_min``, then the zones (the
    naive seeds exempt from both with ``learn.keep_seeds``). Returns ``(pool, final state, stats)``
    with ``stats["credit_pos"], ["credit_neg"]`` ``[P]`` credit totals and ``stats["deviations"]``
    ``[P] int64``, the steps on which the pool's action differed from the naive action ``pi_0``
    (no deviation ever = the pool acts exactly as pi_0, whatever its genes).
    """
    lc = cfg.learn
    P, G, _ = pool.shape
    keep = seed_mask(cfg, pool.device, G) if lc.keep_seeds else None
    ro = Rollout(world, pset, replace(pool, active=select_zones(pool.weight, pool.age, pool.alive, lc.active_size, lc.min_life, keep)), lc.fusion)
    R = ro.R
    dev = pool.device
    specs = cfg.pools
    buffers = {p: RetroBuffer(s.delay(generation), R, G, dev) for p, s in enumerate(specs) if s.potential != "supervised"}
    pos_tot = torch.zeros(P, dtype=torch.float64, device=dev)
    neg_tot = torch.zeros(P, dtype=torch.float64, device=dev)
    deviations = torch.zeros(P, dtype=torch.int64, device=dev)
    steps = 0
    first = torch.arange(P, device=dev) * R  # each pool's first robot: its path is kept for the figures
    path0 = [torch.cat([ro.state.pos[first], ro.state.heading[first, None]], 1)]
    while not bool(ro.state.done.all()):
        pool = ro.pool
        obs, c, actions, info = ro.decide()
        taken = actions.view(P, R)
        shares = vote_shares(c, pool.action, pool.alive, taken) if lc.fusion == "vote" else max_shares(info, G)
        was = ~ro.state.done
        deviations += ((actions != obs.naive.to(actions.device)) & was.to(actions.device)).view(P, R).sum(-1).to(dev)
        s_pos, s_head = ro.state.pos, ro.state.heading
        ro.advance(actions)
        path0.append(torch.cat([ro.state.pos[first], ro.state.heading[first, None]], 1))
        n_pos, n_head = ro.state.pos, ro.state.heading
        dw = torch.zeros(P, G, dtype=torch.float64, device=dev)
        for p, spec in enumerate(specs):
            sl = slice(p * R, (p + 1) * R)
            if spec.potential == "supervised":
                td = world.true_dist[sl]
                rho0 = world.pstar[sl].to(td.device)
                dc = delta_cost(field_at(td, s_pos[sl], s_head[sl]), field_at(td, n_pos[sl], n_head[sl]), rho0)
                dc = dc - blocked_charge(s_pos[sl], s_head[sl], n_pos[sl], n_head[sl], rho0, lc.blocked_cost).to(dc.device)
                entries = [(shares[p], dc.to(dev) * was[sl])]
            else:
                lower = ro.lower.dist_t[sl]
                rho0 = field_at(lower, world.start[sl], world.start_heading[sl])
                buf = buffers[p]
                due = buf.push(s_pos[sl], s_head[sl], n_pos[sl], n_head[sl], shares[p], was[sl])
                done_now = ro.state.done[sl] & was[sl]
                settle = ([due] if due is not None else []) + buf.drain(done_now)
                entries = []
                for a_pos, a_head, b_pos, b_head, sh, valid in settle:
                    dc = delta_cost(field_at(lower, a_pos, a_head), field_at(lower, b_pos, b_head), rho0)
                    dc = dc - blocked_charge(a_pos, a_head, b_pos, b_head, rho0, lc.blocked_cost).to(dc.device)
                    entries.append((sh, dc.to(dev) * valid))
            for sh, dc in entries:
                r = lc.beta * dc
                dw[p] += credit(sh[None].double(), r[None])[0]
        pos_tot += dw.clamp(min=0).sum(-1)
        neg_tot += dw.clamp(max=0).sum(-1)
        acted = was.view(P, R).any(-1)
        weight = pool.weight + dw.to(pool.weight.dtype)
        age = pool.age + (pool.alive & acted[:, None]).to(torch.int64)
        pool = apply_death(replace(pool, weight=weight, age=age), lc.w_min, keep)
        pool = replace(pool, active=select_zones(pool.weight, pool.age, pool.alive, lc.active_size, lc.min_life, keep))
        ro.pool = pool
        steps += 1
    paths = torch.stack(path0, 1).cpu()  # [P, T + 1, 3]
    n0 = ro.state.steps[first].cpu()
    path0 = [paths[p, : int(n0[p]) + 1].tolist() for p in range(P)]
    return ro.pool, ro.state, {"credit_pos": pos_tot, "credit_neg": neg_tot, "deviations": deviations,
                               "batch_steps": steps, "path0": path0}


class Trainer:
    """Owns a run: its domains, predicate set, pools, RNG, history, logger and checkpoints.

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
        self.pool = initial_pool(cfg, self.pset, self.device)
        self.generation = 0
        self.history: list[dict] = []
        self.progress = progress
        self._logger = None
        self._log = log and self.run_dir is not None
        P = len(cfg.pools)
        self.world = make_world(pool_major(self.train_domains, P), cfg.env, self.device, shape=self.shape)

    # ---------------------------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        return {
            "format": CKPT_FORMAT,
            "version": 1,
            "config": to_dict(self.cfg),
            "generation": self.generation,
            "pool": self.pool.state_dict(),
            "rng": self.generator.get_state(),
            "history": self.history,
        }

    def save_checkpoint(self) -> Path:
        """Write ``run_dir/checkpoint.pt`` atomically (temp file + rename)."""
        return atomic_save(self.state_dict(), self.run_dir / CHECKPOINT)

    @classmethod
    def resume(cls, run_dir, cfg: TrainConfig | None = None, log: bool = True, progress: bool = False) -> "Trainer":
        """Continue a run. ``cfg`` (if given) must equal the saved config except ``generations``."""
        run_dir = Path(run_dir)
        ck = load_checkpoint(run_dir / CHECKPOINT if run_dir.is_dir() else run_dir)
        saved = from_dict(ck["config"], source=str(run_dir))
        if cfg is not None:
            a, b = to_dict(cfg), to_dict(saved)
            a.pop("generations"), b.pop("generations")
            if a != b:
                diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
                raise ConfigError(diff[0], f"differs from the checkpoint's config in {run_dir} (resume needs the same config)")
        else:
            cfg = saved
        tr = cls(cfg, run_dir if run_dir.is_dir() else run_dir.parent, log=log, progress=progress)
        pool = pool_from_state_dict(ck["pool"], source=str(run_dir))
        tr.pset.check_spec(pool.spec, source=str(run_dir))
        tr.pool = pool.to(tr.device)
        tr.generator.set_state(ck["rng"])
        tr.generation = int(ck["generation"])
        tr.history = list(ck["history"])
        return tr

    # ------------------------------------------------------------------------------------- training
    @property
    def logger(self):
        if self._logger is None and self._log:
            from torchnav.report.tblog import RunLogger

            self._logger = RunLogger(self.run_dir, purge_step=self.generation if self.generation else None)
            if self.generation == 0:
                self._logger.log_config(to_dict(self.cfg))
        return self._logger

    def train_generation(self) -> dict:
        """One generation: learning episodes on every training domain, then the genetic operators."""
        cfg, g = self.cfg, self.generation
        P, D = len(cfg.pools), len(self.train_domains)
        t0 = time.perf_counter()
        cred_pos = torch.zeros(P, dtype=torch.float64)
        cred_neg = torch.zeros(P, dtype=torch.float64)
        devs = torch.zeros(P, dtype=torch.int64)
        if cfg.mode == "batch":
            self.pool, state, st = learning_episode(self.world, self.pset, self.pool, cfg, g)
            path0 = st["path0"]
            results = domain_results(self.world, state)
            robot_steps = int(state.steps.sum())
            cred_pos += st["credit_pos"].cpu()
            cred_neg += st["credit_neg"].cpu()
            devs += st["deviations"].cpu()
        else:
            order = torch.randperm(D, generator=self.generator).tolist()
            per = [None] * (P * D)
            robot_steps = 0
            for i in order:
                world = make_world(pool_major([self.train_domains[i]], P), cfg.env, self.device, shape=self.shape)
                self.pool, state, st = learning_episode(world, self.pset, self.pool, cfg, g)
                if i == 0:
                    path0 = st["path0"]
                for p, r in enumerate(domain_results(world, state)):
                    per[p * D + i] = r
                robot_steps += int(state.steps.sum())
                cred_pos += st["credit_pos"].cpu()
                cred_neg += st["credit_neg"].cpu()
                devs += st["deviations"].cpu()
            results = per
        dt = time.perf_counter() - t0
        metrics = {"generation": g, "robot_steps": robot_steps, "robot_steps_per_s": robot_steps / dt, "seconds": dt,
                   "pools": {}}
        for p, spec in enumerate(cfg.pools):
            res = results[p * D : (p + 1) * D]
            metrics["pools"][spec.name] = {
                **summarize(res),
                "costs": [r["cost"] for r in res],
                "live": int(self.pool.alive[p].sum()),
                "active": int(self.pool.active[p].sum()),
                "M": spec.delay(g),
                "credit_pos": float(cred_pos[p]),
                "credit_neg": float(cred_neg[p]),
                "deviations": int(devs[p]),
                "deviation_rate": int(devs[p]) / max(1, sum(r["length"] for r in res)),
                "path0": path0[p],
            }
        if cfg.eval_every and (g + 1) % cfg.eval_every == 0 and self.heldout_domains:
            for name, summary in self.evaluate(self.heldout_domains).items():
                metrics["pools"][name]["heldout"] = summary["summary"]
        if self.logger is not None:
            self.logger.log_generation(metrics, self.pool, self.pset.names, [s.name for s in cfg.pools],
                                       [d.name for d in self.train_domains])
            if cfg.paths_every and (g + 1) % cfg.paths_every == 0:
                self.logger.log_paths(self.train_domains[:3], self.evaluate(self.train_domains[:3], record=True), g)
        self.pool, _ = evolve(self.pool, cfg.learn, self.generator, self.allowed)
        self.generation += 1
        self.history.append(metrics)
        if self.run_dir is not None:
            self.save_checkpoint()
        if self.logger is not None:
            self.logger.flush()
        return metrics

    def train(self, callback=None) -> list[dict]:
        """Run the remaining generations; ``callback(metrics)`` after each."""
        while self.generation < self.cfg.generations:
            m = self.train_generation()
            if callback is not None:
                callback(m)
        if self._logger is not None:
            self._logger.close()
        return self.history

    def evaluate(self, domains, fusion: str | None = None, record: bool = False) -> dict:
        """Evaluate every pool, frozen (no learning), on ``domains``: ``{pool name: {"summary", "domains"}}``
        (and ``"trajectory"`` with ``record``); larger maps as in :func:`~torchnav.policy.rollout.evaluate_pools`."""
        res = evaluate_pools(self.pset, self.pool, domains, self.cfg.env, fusion or self.cfg.learn.fusion,
                             self.device, record)
        return {spec.name: r for spec, r in zip(self.cfg.pools, res)}
