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
from torchnav.files import atomic_save
from torchnav.learn.config import TrainConfig, from_dict, to_dict
from torchnav.learn.covering import (
    accept_covers, add_covers, hindsight_chain, is_proposable, keyed_death, keyed_zone, seed_margin_alpha,
)
from torchnav.learn.credit import (
    StepBuffer, action_delta_cost, camp_shares, counterfactual_credit, credit, field_at, field_at3, max_shares,
    regret_and_best, vote_shares,
)
from torchnav.learn.genetic import apply_death, evolve, select_zones
from torchnav.learn.runs import CHECKPOINT, CKPT_FORMAT, load_checkpoint
from torchnav.policy.genes import (
    ROLE_DILUTER, GenePool, empty_keyed, empty_pool, joint, pool_from_state_dict, seed_naive, set_pool_slice,
)
from torchnav.policy.rollout import Rollout, evaluate_pools, pool_major
from torchnav.world.env import World, make_world, resolve_device
from torchnav.world.metrics import domain_results, summarize
from torchnav.world.sets import load_sets


def initial_pool(cfg: TrainConfig, pset, device) -> GenePool:
    """``P`` pools with the 3 naive genes (mature, active, weight ``w_seed``) where the pool asks for them;
    with ``learn.tie_break = "seed_margin"`` the seeds carry the margin terms; with ``learn.covering``
    on, an empty keyed block of ``learn.cover_capacity`` slots."""
    from torchnav.policy.predicates import keyed_columns

    lc = cfg.learn
    P, G = len(cfg.pools), lc.capacity
    pool = seed_naive(empty_pool(P, G, pset.spec(), device), pset.names, weight=lc.w_seed)
    keep = torch.tensor([p.seed_naive for p in cfg.pools], device=device)[:, None]
    alive = pool.alive & keep
    alpha = seed_margin_alpha(pool.alpha, pset.names, lc.seed_margin) if lc.tie_break == "seed_margin" else pool.alpha
    keyed = None
    if lc.covering != "off":
        keyed = empty_keyed(P, lc.cover_capacity, keyed_columns(pset), lc.key_scheme, device)
    return replace(
        pool,
        alive=alive,
        active=pool.active & keep,
        age=torch.where(alive, lc.min_life, 0),
        alpha=torch.where(alive[..., None], alpha, 0.0),
        keyed=keyed,
    )


def with_zones(pool: GenePool, lc, keep) -> GenePool:
    """The zones after a change of weights: the dense genes' active zone (:func:`select_zones`); every
    live keyed gene is active (covering genes are born mature and sit outside ``N``)."""
    pool = replace(pool, active=select_zones(pool.weight, pool.age, pool.alive, lc.active_size, lc.min_life, keep))
    if pool.keyed is not None:
        pool = replace(pool, keyed=replace(pool.keyed, active=pool.keyed.alive.clone()))
    return pool


def seed_mask(cfg: TrainConfig, device="cpu", G: int | None = None) -> torch.Tensor:
    """``[P, G] bool`` the slots of the 3 naive seed genes: slots 0..2 of every pool that is seeded
    (:func:`initial_pool` puts them there; with ``learn.keep_seeds`` they never leave)."""
    P, G = len(cfg.pools), (cfg.learn.capacity if G is None else G)
    m = torch.zeros(P, G, dtype=torch.bool, device=device)
    m[:, :3] = torch.tensor([p.seed_naive for p in cfg.pools], device=device)[:, None]
    return m


def learning_episode(world: World, pset, pool: GenePool, cfg: TrainConfig, generation: int,
                     domains: torch.Tensor | None = None, max_len: torch.Tensor | None = None,
                     views: torch.Tensor | None = None):
    """One learning episode for every robot of ``world`` (``B = P * R``, pool-major).

    The pool's weights, ages, zones and deaths change at every step, in this order: each step's credit
    ``R = beta * dC`` (summed over the pool's robots; a step that left the state unchanged gets
    ``dC = -learn.blocked_cost / rho(s0)``; ``learn.credit`` says which genes are paid), then ageing, then
    death at ``w_min``, then the zones (the naive seeds exempt from both with ``learn.keep_seeds``).
    With ``learn.covering`` on, covering genes join the pool's keyed block during the episode
    (``"step"``) or at its end (``"end"``). Returns ``(pool, final state, stats)`` with
    ``stats["credit_pos"], ["credit_neg"]`` ``[P]`` credit totals, ``stats["deviations"]`` ``[P] int64``,
    the steps on which the pool's action differed from the naive action ``pi_0`` (no deviation ever =
    the pool acts exactly as pi_0, whatever its genes), ``stats["covered"]``, ``["cover_skipped"]``,
    ``["cover_died"]`` ``[P] int64`` covering genes added, skipped for want of slots, and dead.
    ``domains [R] int64``: the training-domain index of each of a pool's robots (default ``0 .. R-1``),
    recorded in the covering genes for :func:`torchnav.learn.genetic.accept_covers` (the trainer's job).
    ``max_len [B] float64`` (optional): a robot still running after this many steps stops there as a
    failure (with ``cover_accept = "length"`` the trainer passes each domain's best accepted length: a
    longer test episode can no longer pass). ``views [B, H, W] int64`` (optional): the world's
    :func:`~torchnav.policy.keys.view_hash_map`, which a caller running many episodes on one world
    computes once.
    """
    from torchnav.world.env import next_states

    lc = cfg.learn
    P, G, _ = pool.shape
    keep = seed_mask(cfg, pool.device, G) if lc.keep_seeds else None
    ro = Rollout(world, pset, with_zones(pool, lc, keep), lc.fusion, views=views)
    R = ro.R
    dev = pool.device
    specs = cfg.pools
    covers = [lc.covering != "off" and s.potential in lc.cover_potentials and ro.pool.keyed is not None for s in specs]
    buffers = {p: StepBuffer(s.delay(generation)) for p, s in enumerate(specs) if s.potential != "supervised"}
    pos_tot = torch.zeros(P, dtype=torch.float64, device=dev)
    neg_tot = torch.zeros(P, dtype=torch.float64, device=dev)
    deviations = torch.zeros(P, dtype=torch.int64, device=dev)
    covered = torch.zeros(P, dtype=torch.int64)
    skipped = torch.zeros(P, dtype=torch.int64)
    died = torch.zeros(P, dtype=torch.int64)
    n_cover = torch.zeros(P * R, dtype=torch.int64)  # covering genes per robot this episode
    pending: list[tuple[int, int, int, int]] = []  # "end": (pool, robot, code, best) in order
    limit = lc.cover_per_episode
    dom = torch.arange(R) if domains is None else domains.cpu()
    accept = lc.cover_accept == "length"

    def candidates(p, robots, codes, best, limited, chains=None):
        """``(pools, codes, best, domains)`` lists for robots ``robots`` (global indices) of pool ``p``,
        new proposals only (not tabu, key not covered yet), at most ``cover_per_episode`` per robot and
        episode where ``limited``; ``chains {robot: [(code, action), ...]}`` the rest of each proposal."""
        out = ([], [], [], [])
        seen = {(e[0], e[2]) for e in pending}
        for b, code, a in zip(robots.tolist(), codes.tolist(), best.tolist()):
            if limited and limit and int(n_cover[b]) >= limit:
                continue
            items = [(code, a)] + (chains.get(b, []) if chains else [])
            items = [(k, x) for k, x in items if (p, k) not in seen and is_proposable(ro.pool.keyed, p, k, x)]
            if not items or items[0][0] != code:  # the proposal's own state must be new
                continue
            n_cover[b] += 1
            for k, x in items:
                seen.add((p, k))
                out[0].append(p), out[1].append(k), out[2].append(x), out[3].append(int(dom[b % R]))
        return out

    def cover_now(pool, p, robots, codes, best, chains=None):
        """Add covering genes now (``"step"``) or record them (``"end"``); returns the pool."""
        if not len(robots):
            return pool
        later = lc.covering == "end" or (accept and specs[p].potential != "supervised")
        lists = candidates(p, robots, codes, best, limited=later or specs[p].potential != "supervised", chains=chains)
        if not lists[0]:
            return pool
        if later:
            pending.extend(zip(lists[0], lists[3], lists[1], lists[2]))
            return pool
        keyed, added, full = add_covers(pool.keyed, lc, *lists[:3], domains=lists[3], test_gen=generation, min_idle=steps + 1)
        covered[p] += added
        skipped[p] += full
        return replace(pool, keyed=keyed)

    steps = 0
    first = torch.arange(P, device=dev) * R  # each pool's first robot: its path is kept for the figures
    path0 = [torch.cat([ro.state.pos[first], ro.state.heading[first, None]], 1)]
    sup = [p for p, s in enumerate(specs) if s.potential == "supervised"]
    B = P * R
    cycles = lc.on_cycle != "off" and ro.pool.keyed is not None and lc.covering != "off"
    fail_now = torch.zeros(B, dtype=torch.bool, device=dev)
    looped = torch.zeros(P, dtype=torch.int64)
    if cycles:
        H, W = world.occupied.shape[1:]
        last_visit = torch.full((B, H * W * 4), -1, dtype=torch.int32, device=dev)  # step of the last visit
        last_change = torch.zeros(B, dtype=torch.int32, device=dev)  # step at which the memory last changed
        last_act = torch.full((B, ro.pool.K), -1, dtype=torch.int32, device=dev)  # step a keyed gene last acted
        bidx = torch.arange(B, device=dev)
    while not bool(ro.state.done.all()):
        pool = ro.pool
        obs, c, actions, info = ro.decide()
        was = ~ro.state.done
        s_pos, s_head = ro.state.pos, ro.state.heading
        if cycles:
            t_now = ro.state.steps.to(torch.int32).to(dev)
            sidx = ((s_pos[:, 0] * W + s_pos[:, 1]) * 4 + s_head).to(dev)
            lv = last_visit[bidx, sidx]
            rep = was.to(dev) & (lv >= 0) & (lv >= last_change)
            if bool(rep.any()) and lc.on_cycle == "fail":
                fail_now = rep
                looped += rep.view(P, R).sum(-1).cpu()
            elif bool(rep.any()):
                kill = torch.zeros(P, pool.K, dtype=torch.bool, device=dev)
                for b in torch.nonzero(rep).flatten().tolist():
                    kill[b // R] |= last_act[b] >= lv[b]
                if bool(kill.any()):
                    kg, nd = keyed_death(pool.keyed, lc.w_min, kill)
                    looped += nd.cpu()
                    died += nd.cpu()
                    pool = replace(pool, keyed=kg)
                    ro.pool = pool
                    obs, c, actions, info = ro.decide()
            last_visit[bidx[was.to(dev)], sidx[was.to(dev)]] = t_now[was.to(dev)]
        p3, h3 = next_states(world, s_pos, s_head)  # [B, 3, 2], [B, 3]: the successors of F, L, R
        codes = ro.codes() if any(covers) else None
        rho_s = rho3 = None
        if sup:
            td = world.true_dist
            rho_s = field_at(td, s_pos, s_head)
            rho3 = field_at3(td, p3, h3)
        if sup and any(covers[p] for p in sup):  # supervised regret is known at once
            before = pool.K and int(pool.keyed.alive.sum())
            for p in sup:
                if not covers[p]:
                    continue
                sl = slice(p * R, (p + 1) * R)
                reg, best = regret_and_best(rho3[sl])
                a = actions[sl].to(reg.device)
                bad = was[sl].to(reg.device) & (reg.gather(1, a[:, None])[:, 0] > 0)
                robots = torch.nonzero(bad).flatten()
                pool = cover_now(pool, p, robots + p * R, codes[sl][robots], best[robots])
            if int(pool.keyed.alive.sum()) != before:  # decide again with the new genes
                ro.pool = pool
                obs, c, actions, info = ro.decide()
        taken = actions.view(P, R)
        _, action_all, alive_all, _ = joint(pool)
        GK = action_all.shape[1]
        credited = alive_all.clone()
        if pool.keyed is not None:
            credited[:, G:] &= pool.keyed.role != ROLE_DILUTER
        if lc.credit == "counterfactual":
            shares = camp_shares(c, action_all, credited)
        elif lc.fusion == "vote":
            shares = vote_shares(c, action_all, credited, taken)
        else:
            shares = max_shares(info, GK)
        deviations += ((actions != obs.naive.to(actions.device)) & was.to(actions.device)).view(P, R).sum(-1).to(dev)
        if pool.keyed is not None:  # keyed covering genes that voted for the action taken
            kg = pool.keyed
            acted_k = (c[..., G:] > 0) & (kg.action[:, None, :] == taken[..., None]) & (kg.role == 0)[:, None, :] \
                & kg.alive[:, None, :] & was.view(P, R, 1).to(dev)
            if bool(acted_k.any()):
                n_act = acted_k.sum(1)
                pool = replace(pool, keyed=replace(kg, hits=kg.hits + n_act, hit_age=torch.where(n_act > 0, kg.age, kg.hit_age)))
                if cycles:
                    last_act = torch.where(acted_k.view(B, -1), t_now[:, None], last_act)
        ro.advance(actions)
        if max_len is not None:  # a test that can no longer pass stops here
            over = ~ro.state.done & (ro.state.steps.double() > max_len.to(ro.state.steps.device))
            if bool(over.any()):
                fail_now = fail_now | over.to(fail_now.device)
        if bool(fail_now.any()):  # a cycle (or an over-long test): the episode ends here as a failure
            ro.state = replace(ro.state, done=ro.state.done | fail_now.to(ro.state.done.device))
            fail_now = torch.zeros_like(fail_now)
        if cycles:
            changed = (ro.seen.new_occupied | ro.seen.new_free).any(-1).to(dev)
            last_change = torch.where(changed, ro.state.steps.to(torch.int32).to(dev), last_change)
        path0.append(torch.cat([ro.state.pos[first], ro.state.heading[first, None]], 1))
        blocked = (p3[:, 0] == s_pos).all(-1)  # the forward successor is the state itself
        dw = torch.zeros(P, GK, dtype=torch.float64, device=dev)
        for p, spec in enumerate(specs):
            sl = slice(p * R, (p + 1) * R)
            if spec.potential == "supervised":
                rho0 = world.pstar[sl].to(rho3.device)
                dc3 = action_delta_cost(rho_s[sl], rho3[sl], rho0, blocked[sl], lc.blocked_cost)
                entries = [(shares[p], dc3.to(dev) * was[sl, None], taken[p])]
            else:
                lower = ro.lower.dist_t[sl]
                rho0 = field_at(lower, world.start[sl], world.start_heading[sl])
                buf = buffers[p]
                e = {"p3": p3[sl], "h3": h3[sl], "pos": s_pos[sl], "head": s_head[sl], "share": shares[p],
                     "valid": was[sl], "taken": taken[p], "blocked": blocked[sl]}
                if covers[p]:
                    e["code"] = codes[sl]
                if pool.keyed is not None:
                    e["kkey"] = pool.keyed.key[p]  # who holds each keyed slot now (slots may be reused)
                due = buf.push(e)
                done_now = ro.state.done[sl] & was[sl]
                settle = ([due] if due is not None else []) + buf.drain(done_now)
                entries = []
                for en in settle:
                    r_s = field_at(lower, en["pos"], en["head"])
                    r3 = field_at3(lower, en["p3"], en["h3"])
                    dc3 = action_delta_cost(r_s, r3, rho0, en["blocked"], lc.blocked_cost)
                    valid = en["valid"].to(dc3.device)
                    share = en["share"]
                    if "kkey" in en:  # a keyed slot reused since the step was taken: its new gene gets nothing
                        same = torch.cat([torch.ones(G, dtype=torch.bool, device=dev), pool.keyed.key[p] == en["kkey"]])
                        share = share * same[None, :].to(share.dtype)
                    entries.append((share, dc3.to(dev) * valid[:, None].to(dev), en["taken"]))
                    if covers[p]:
                        reg, best = regret_and_best(r3)
                        tk = en["taken"].to(reg.device)
                        bad = valid & (reg.gather(1, tk[:, None])[:, 0] >= lc.cover_min_regret)
                        robots = torch.nonzero(bad).flatten()
                        chains = None
                        if lc.cover_chain > 1 and len(robots):
                            chains = {}
                            for j in robots.tolist():
                                b = p * R + j
                                if limit and int(n_cover[b]) >= limit:
                                    continue
                                chains[b] = hindsight_chain(
                                    world.offsets.cpu(), world.goal[b].tolist(), ro.state.memory[b].cpu(), lower[j], int(ro.fingerprint[b]), en["pos"][j].tolist(),
                                    int(en["head"][j]), int(best[j]), lc.cover_chain, pool.keyed.scheme)
                        pool = cover_now(pool, p, robots + p * R, en["code"][robots.to(en["code"].device)], best[robots], chains)
            for sh, dc3, tk in entries:
                if lc.credit == "counterfactual":
                    dw[p] += lc.beta * counterfactual_credit(sh[None].double(), action_all[p : p + 1], dc3[None])[0]
                else:
                    r = lc.beta * dc3.gather(1, tk.to(dc3.device)[:, None])[:, 0]
                    dw[p] += credit(sh[None].double(), r[None])[0]
        pos_tot += dw.clamp(min=0).sum(-1)
        neg_tot += dw.clamp(max=0).sum(-1)
        acted = was.view(P, R).any(-1)
        weight = pool.weight + dw[:, :G].to(pool.weight.dtype)
        age = pool.age + (pool.alive & acted[:, None]).to(torch.int64)
        pool = apply_death(replace(pool, weight=weight, age=age), lc.w_min, keep)
        if pool.keyed is not None:
            kg = pool.keyed
            kg = replace(kg, weight=kg.weight + dw[:, G:].to(kg.weight.dtype), age=kg.age + (kg.alive & acted[:, None]).to(torch.int64))
            if accept:  # covering genes die by rejection only; their weight stays positive (pi_2 needs w > 0)
                kg = replace(kg, weight=torch.where(kg.alive, kg.weight.clamp(min=lc.w_min), kg.weight))
            else:
                kg, nd = keyed_death(kg, lc.w_min)
                died += nd.cpu()
            pool = replace(pool, keyed=kg)
        pool = with_zones(pool, lc, keep)
        ro.pool = pool
        steps += 1
    pool = ro.pool
    for q in range(P):
        sel = [e for e in pending if e[0] == q]
        if sel and not accept:  # with cover_accept the trainer adds them after the test
            keyed, added, full = add_covers(pool.keyed, lc, [e[0] for e in sel], [e[2] for e in sel], [e[3] for e in sel],
                                            domains=[e[1] for e in sel], test_gen=generation + 1, min_idle=steps + 1)
            covered[q] += added
            skipped[q] += full
            pool = replace(pool, keyed=keyed)
    if pool.keyed is not None:  # the evaluated pool's keyed zone (cover_probation, cover_accept)
        pool = replace(pool, keyed=replace(pool.keyed, active=keyed_zone(pool.keyed, lc.cover_probation, lc.cover_accept)))
    paths = torch.stack(path0, 1).cpu()  # [P, T + 1, 3]
    n0 = ro.state.steps[first].cpu()
    path0 = [paths[p, : int(n0[p]) + 1].tolist() for p in range(P)]
    return pool, ro.state, {"credit_pos": pos_tot, "credit_neg": neg_tot, "deviations": deviations,
                            "batch_steps": steps, "path0": path0, "covered": covered, "cover_skipped": skipped,
                            "cover_died": died, "cover_looped": looped, "pending": pending if accept else [],
                            "steps": steps}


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
        # the best frozen pool so far, per pool (lowest frozen mean cost on the training domains at an
        # evaluation): its genes, and {"generation", "mean_cost", "success_rate"} per pool
        self.best_pool: GenePool | None = None
        self.best: list[dict | None] = [None] * len(cfg.pools)
        # learn.cover_accept = "length": the best accepted episode length per pool and training domain
        self.best_len = torch.full((len(cfg.pools), len(self.train_domains)), float("inf"), dtype=torch.float64)
        self.progress = progress
        self._logger = None
        self._log = log and self.run_dir is not None
        P = len(cfg.pools)
        self.world = make_world(pool_major(self.train_domains, P), cfg.env, self.device, shape=self.shape)
        self._views = None  # keys.view_hash_map of self.world, computed on first use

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
            "best_pool": None if self.best_pool is None else self.best_pool.state_dict(),
            "best": self.best,
            "best_len": self.best_len.clone(),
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
        if ck.get("best_pool") is not None:
            tr.best_pool = pool_from_state_dict(ck["best_pool"], source=str(run_dir)).to(tr.device)
            tr.best = list(ck["best"])
        if "best_len" in ck:
            tr.best_len = ck["best_len"].clone()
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
        cov = {k: torch.zeros(P, dtype=torch.int64) for k in
               ("covered", "cover_skipped", "cover_died", "cover_looped", "cover_accepted", "cover_rejected")}

        def judge(results, doms, st):
            """learn.cover_accept: test the untested covering genes of the domains ``doms`` that just ran,
            then add the episode's proposals of the domains that passed (the others were made in a
            context that is gone)."""
            if cfg.learn.cover_accept != "length" or self.pool.keyed is None:
                return
            from torchnav.learn.covering import add_covers, keyed_zone

            lengths = {(p, d): results[p * len(doms) + j]["length"] for p in range(P) for j, d in enumerate(doms)}
            kg, self.best_len, acc, rej, passed = accept_covers(self.pool.keyed, g, lengths, self.best_len)
            cov["cover_accepted"] += acc.cpu()
            cov["cover_rejected"] += rej.cpu()
            for p in range(P):
                sel = [e for e in st["pending"] if e[0] == p and passed.get((p, e[1]), True)]
                if sel:
                    kg, added, full = add_covers(kg, cfg.learn, [e[0] for e in sel], [e[2] for e in sel], [e[3] for e in sel],
                                                 domains=[e[1] for e in sel], test_gen=g + 1, min_idle=st["steps"] + 1)
                    cov["covered"][p] += added
                    cov["cover_skipped"][p] += full
            kg = replace(kg, active=keyed_zone(kg, cfg.learn.cover_probation, cfg.learn.cover_accept))
            self.pool = replace(self.pool, keyed=kg)

        def absorb(st):
            """Add one learning episode's credit, deviation and covering counts to the generation's."""
            cred_pos.add_(st["credit_pos"].cpu())
            cred_neg.add_(st["credit_neg"].cpu())
            devs.add_(st["deviations"].cpu())
            for k in st:
                if k in cov:
                    cov[k] += st[k]

        cut = cfg.learn.cover_accept == "length" and self.pool.keyed is not None
        if cfg.mode == "batch":
            max_len = self.best_len.reshape(-1) if cut else None  # pool-major, like the robots
            if self._views is None and self.pool.keyed is not None and self.pool.keyed.scheme == "origin+view":
                from torchnav.policy.keys import view_hash_map

                self._views = view_hash_map(self.world)  # the same world every generation: hash it once
            self.pool, state, st = learning_episode(self.world, self.pset, self.pool, cfg, g, max_len=max_len,
                                                    views=self._views)
            path0 = st["path0"]
            results = domain_results(self.world, state)
            judge(results, list(range(D)), st)
            robot_steps = int(state.steps.sum())
            absorb(st)
        else:
            order = torch.randperm(D, generator=self.generator).tolist()
            per = [None] * (P * D)
            robot_steps = 0
            for i in order:
                world = make_world(pool_major([self.train_domains[i]], P), cfg.env, self.device, shape=self.shape)
                self.pool, state, st = learning_episode(world, self.pset, self.pool, cfg, g, domains=torch.tensor([i]),
                                                        max_len=self.best_len[:, i].clone() if cut else None)
                if i == 0:
                    path0 = st["path0"]
                res_i = domain_results(world, state)
                judge(res_i, [i], st)
                for p, r in enumerate(res_i):
                    per[p * D + i] = r
                robot_steps += int(state.steps.sum())
                absorb(st)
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
            if self.pool.keyed is not None:
                kg = self.pool.keyed
                m = metrics["pools"][spec.name]
                m["covering_genes"] = int((kg.alive[p] & (kg.role[p] != ROLE_DILUTER)).sum())
                m["diluters"] = int((kg.alive[p] & (kg.role[p] == ROLE_DILUTER)).sum())
                for k in cov:
                    m[k] = int(cov[k][p])
        self.pool, _ = evolve(self.pool, cfg.learn, self.generator, self.allowed)
        # the frozen pool (as checkpointed: no learning, weights and zones fixed): on the training domains
        # every `frozen_every` generations (the best one is kept), on the held-out domains every
        # `eval_every` (one batch when both are due); a resumed run evaluates at the same generations
        do_frozen = bool(cfg.frozen_every) and (g + 1) % cfg.frozen_every == 0
        do_held = bool(cfg.eval_every) and bool(self.heldout_domains) and (g + 1) % cfg.eval_every == 0
        doms = (self.train_domains if do_frozen else []) + (self.heldout_domains if do_held else [])
        do_paths = self.logger is not None and bool(cfg.paths_every) and (g + 1) % cfg.paths_every == 0
        paths = None
        if doms:
            # the paths figure is the first 3 training domains: recorded in the same batch when it is due
            res = self.evaluate(doms, record=do_paths and do_frozen)
            if do_paths and do_frozen:
                n = min(3, D)
                paths = {k: {"domains": r["domains"][:n], "trajectory": r["trajectory"][:, :n]} for k, r in res.items()}
            for p, spec in enumerate(cfg.pools):
                rs = res[spec.name]["domains"]
                m = metrics["pools"][spec.name]
                if do_frozen:
                    fz = rs[:D]
                    m["frozen"] = dict(summarize(fz), costs=[r["cost"] for r in fz])
                    b = self.best[p]
                    if b is None or m["frozen"]["mean_cost"] < b["mean_cost"]:
                        self.best[p] = {"generation": g, "mean_cost": m["frozen"]["mean_cost"],
                                        "success_rate": m["frozen"]["success_rate"]}
                        self.best_pool = set_pool_slice(self.pool if self.best_pool is None else self.best_pool, p, self.pool)
                    m["best"] = dict(self.best[p])
                if do_held:
                    m["heldout"] = summarize(rs[D:] if do_frozen else rs)
        if self.logger is not None:
            self.logger.log_generation(metrics, self.pool, self.pset.names, [s.name for s in cfg.pools],
                                       [d.name for d in self.train_domains])
            if do_paths:
                self.logger.log_paths(self.train_domains[:3], paths or self.evaluate(self.train_domains[:3], record=True), g)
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

    def evaluate(self, domains, fusion: str | None = None, record: bool = False, best: bool = False) -> dict:
        """Evaluate every pool, frozen (no learning), on ``domains``: ``{pool name: {"summary", "domains"}}``
        (and ``"trajectory"`` with ``record``); ``best``: the best frozen pools (:attr:`best_pool`) instead
        of the last. Larger maps as in :func:`~torchnav.policy.rollout.evaluate_pools`."""
        if best and self.best_pool is None:
            raise ConfigError("--best", "this run has no evaluated pool yet (frozen_every = 0 or no generation done)")
        pool = self.best_pool if best else self.pool
        res = evaluate_pools(self.pset, pool, domains, self.cfg.env, fusion or self.cfg.learn.fusion, self.device, record)
        return {spec.name: r for spec, r in zip(self.cfg.pools, res)}
