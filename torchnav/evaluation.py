"""Evaluation: a gene pool, a run, or a planner on maps, as per-map records.

:func:`evaluate` runs fixed policies (no learning) once on every map and returns one
:class:`Evaluation` per policy: its :class:`MapRecord` per map (``|p*|``, ``|p|``,
``C = |p| / |p*|``, success, and, where the policy can differ from pi_0, its deviating steps) and
their :attr:`~Evaluation.summary`. What it evaluates (``target``):

* ``"naive"``: the naive freespace planner pi_0;
* ``"cautious"``: the cautious planner, unknown cells cost ``unknown_cost`` (``K``);
* a :class:`~torchnav.policy.genes.GenePool` or a pool file: every pool of it;
* a run folder, a ``checkpoint.pt`` or a :class:`~torchnav.learn.runs.Run`: the run's pools and, for a
  run with a learned prior, its learned planner pi_L alone; with ``planner=True`` pi_L only.

The maps are Domains (a list or any iterable; a generator is read batch by batch), a
:class:`~torchnav.world.sets.DomainsConfig` (a generated set, as in a run file), or map files and
folders. ``torchnav naive`` and ``torchnav eval`` print these evaluations as tables, and their
``--json`` is :func:`as_json`. Tested in ``tests/test_evaluation.py`` (and through the CLI in
``tests/test_cli.py``).

Example::

    from torchnav import evaluate, office

    pi0, = evaluate("naive", office(n=5))
    print(pi0.summary["mean_cost"], [r.cost for r in pi0.records])
    pools = evaluate("runs/paper", heldout=True, baseline=True)  # the run's pools, then pi_0
    print(pools[0].name, pools[0].summary["mean_cost"], pools[0].deviation_rate)
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields, replace
from itertools import islice
from pathlib import Path
from typing import Callable, Iterable, Sequence

from torchnav.errors import ConfigError
from torchnav.world.env import EnvConfig

#: maps per planner batch: memory stays bounded, and a long set reports progress
MAPS_PER_BATCH = 128


@dataclass(frozen=True)
class MapRecord:
    """One policy on one map.

    Attributes:
        name: the map's name.
        pstar: ``|p*|``, the shortest path's steps on the true map.
        length: ``|p|``, the robot's steps; the step cap for a failure (so ``cost = length / pstar``).
        cost: ``C = |p| / |p*|``.
        success: whether the robot reached the goal within the cap (a failure is no path cost).
        deviations: the steps on which the policy's action differed from pi_0's (None for pi_0).
        fallbacks: the steps on which the loop guard took pi_0's action at a repeated state (gene pools
            and pi_L; None where there is no guard).
    """

    name: str
    pstar: int
    length: int
    cost: float
    success: bool
    deviations: int | None = None
    fallbacks: int | None = None

    def to_dict(self) -> dict:
        """The JSON record: ``name, pstar, length, cost, success`` and, where defined, ``deviations`` and
        ``fallbacks``."""
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}

    @classmethod
    def from_dict(cls, d: dict) -> "MapRecord":
        """The record of a :func:`torchnav.world.metrics.domain_results` row (or of :meth:`to_dict`)."""
        dev, fb = d.get("deviations"), d.get("fallbacks")
        return cls(str(d["name"]), int(d["pstar"]), int(d["length"]), float(d["cost"]), bool(d["success"]),
                   None if dev is None else int(dev), None if fb is None else int(fb))


def summary(records: Sequence[MapRecord]) -> dict:
    """``mean_cost, std_cost, min_cost, max_cost, success_rate`` over ``records`` (population std), as
    :func:`torchnav.world.metrics.summarize` gives them."""
    from torchnav.world.metrics import summarize

    return summarize([r.to_dict() for r in records])


def deviation_rate(records: Sequence[MapRecord]) -> float | None:
    """The deviating steps' share of all steps, ``sum deviations / sum |p|`` (None where a record has no
    deviations: pi_0)."""
    if any(r.deviations is None for r in records):
        return None
    return sum(r.deviations for r in records) / max(1, sum(r.length for r in records))


@dataclass(frozen=True)
class Evaluation:
    """One policy's records on every map, with what it was.

    Attributes:
        name: ``"naive"``, ``"cautious"``, ``"learned planner"``, or the pool's name (a run's pool spec
            name; for a pool file its path, with ``[p]`` when it holds several pools).
        kind: ``"naive"`` (pi_0), ``"cautious"``, ``"planner"`` (pi_L), ``"pool"`` (a pool file or a
            GenePool), ``"train"`` or ``"tune"`` (a pool of a training or tuning run).
        records: one :class:`MapRecord` per map, in the maps' order.
        env: the world settings it ran under.
        fusion: the fusion rule (pools).
        potential, M0, dM: a run pool's credit potential and retrospective delay schedule.
        best: a training run's best frozen pool (``evaluate(..., best=True)``) rather than its last.
        generation: a run's generations (rounds) behind the pool (for ``best``, the best one's, 1-based).
        price: a planner's cost of an unknown cell, in words (``"2"``, ``"1 + 10 q"``, ...).
    """

    name: str
    kind: str
    records: tuple[MapRecord, ...]
    env: EnvConfig
    fusion: str | None = None
    potential: str | None = None
    M0: int | None = None
    dM: int | None = None
    best: bool = False
    generation: int | None = None
    price: str | None = None

    @property
    def summary(self) -> dict:
        """:func:`summary` of the records."""
        return summary(self.records)

    @property
    def deviation_rate(self) -> float | None:
        """:func:`deviation_rate` of the records (None for pi_0)."""
        return deviation_rate(self.records)

    @property
    def domains(self) -> list[dict]:
        """The records as JSON dicts (:meth:`MapRecord.to_dict`)."""
        return [r.to_dict() for r in self.records]

    def to_dict(self) -> dict:
        """The JSON object of one policy in ``torchnav eval --json``'s ``pools`` list."""
        if self.kind in ("train", "tune"):
            head = {"name": self.name, "potential": self.potential, "M0": self.M0, "dM": self.dM, "fusion": self.fusion,
                    "kind": self.kind, "best": self.best, "generation": self.generation}
            return head | {"summary": self.summary, "domains": self.domains, "deviation_rate": self.deviation_rate}
        if self.kind == "planner":
            return {"name": self.name, "potential": None, "kind": self.kind, "best": False, "generation": self.generation,
                    "domains": self.domains, "summary": self.summary, "deviation_rate": self.deviation_rate}
        out = {"name": self.name} | ({"fusion": self.fusion} if self.kind == "pool" else {"kind": self.kind})
        out |= {"summary": self.summary, "domains": self.domains}
        return out | ({} if self.deviation_rate is None else {"deviation_rate": self.deviation_rate})


def as_json(evaluations: Sequence[Evaluation]) -> dict:
    """The object ``torchnav naive --json`` and ``torchnav eval --json`` print.

    pi_0 beside other policies (``evaluate(..., baseline=True)``) goes under ``"naive"``. One evaluation
    that is no run's pool is flat, ``{"domains", "summary"}`` (a planner's with its ``"deviation_rate"``);
    otherwise ``{"pools": [Evaluation.to_dict(), ...]}``.
    """
    rest = [e for e in evaluations if e.kind != "naive"] or list(evaluations[:1])
    naive = [e for e in evaluations if e.kind == "naive" and e is not rest[0]]
    if len(rest) == 1 and rest[0].kind not in ("train", "tune"):
        e = rest[0]
        out = {"domains": e.domains, "summary": e.summary}
        if e.kind in ("cautious", "planner"):
            out["deviation_rate"] = e.deviation_rate
    else:
        out = {"pools": [e.to_dict() for e in rest]}
    if naive:
        out["naive"] = {"domains": naive[0].domains, "summary": naive[0].summary}
    return out


# --------------------------------------------------------------------------------------------------
# what is evaluated: pools, runs, planners
# --------------------------------------------------------------------------------------------------
def pool_predicates(pool, source: str = "pool"):
    """The predicate set ``pool`` was made for (its ``spec``: preset, ``H x W``, radius); a set that does
    not match the spec raises ConfigError naming ``source``."""
    from torchnav.policy.predicates import family_settings, predicate_set

    spec = pool.spec
    pset = predicate_set(spec.get("preset") or "paper", int(spec["H"]), int(spec["W"]), radius=spec["radius"],
                         settings=family_settings(spec))
    pset.check_spec(spec, source=source)
    return pset


def read_pool(path, device="cpu"):
    """``(pool, predicate set)`` of a pool file."""
    from torchnav.policy.genes import load_pool

    pool = load_pool(path, device=device)
    return pool, pool_predicates(pool, str(path))


def naive_gene_pool(domains: Sequence = (), preset: str | None = None, radius: float = 5, device="cpu"):
    """``(pool, predicate set)``: the built-in ``naive`` pool (the 3 naive genes, which act as pi_0) over the
    predicate preset ``preset`` (default ``paper``) of radius ``radius`` for ``domains``' common shape
    (none: ``100 x 100``)."""
    from torchnav.policy.genes import naive_pool
    from torchnav.policy.predicates import predicate_set
    from torchnav.world.sets import common_shape

    shape = common_shape(domains) if domains else (100, 100)
    pset = predicate_set(preset or "paper", *shape, radius=radius)
    return naive_pool(pset, device=device), pset


def office_maps(n: int, seed: int = 0) -> Iterable:
    """The generated office maps ``0 .. n - 1`` of ``seed`` (:func:`~torchnav.world.office.office`), made
    lazily, :data:`MAPS_PER_BATCH` at a time: a long set never sits in memory whole."""
    from torchnav.world.office import office

    k = MAPS_PER_BATCH
    return (d for i in range(0, n, k) for d in office(n=min(k, n - i), seed=seed, start=i))


def pools_of(target, device="cpu"):
    """``(pool, predicate set, pool names, run)`` of ``target``: ``"naive"`` (the built-in naive pool,
    named ``naive``), a run folder or ``checkpoint.pt`` (its pools by their specs' names, and the
    :class:`~torchnav.learn.runs.Run`), or a pool file (``NAME[p]`` per pool; run None)."""
    if str(target) == "naive":
        return (*naive_gene_pool(device=device), ["naive"], None)
    if is_run(target):
        from torchnav.learn.runs import load_run

        run = load_run(target)
        return run.pool, run_predicates(run)[0], run.pool_names, run
    pool, pset = read_pool(target, device)
    return pool, pset, [f"{Path(target).name}[{p}]" for p in range(pool.shape[0])], None


def run_predicates(run):
    """``(predicate set, training domains, held-out domains)`` of a :class:`~torchnav.learn.runs.Run`
    (the set with the run's trained prior network, when it has one)."""
    from torchnav.world.sets import load_sets

    train, held, shape = load_sets(run.cfg.train_domains, run.cfg.heldout_domains)
    return run.predicate_set(shape), train, held


def is_run(target) -> bool:
    """Whether the path ``target`` names a run: a folder, or a ``checkpoint.pt``."""
    path = Path(target)
    return path.is_dir() or path.name == "checkpoint.pt"


def planner_price(fam) -> str:
    """What an unknown cell costs the learned planner of the ``prior`` family ``fam`` (its ``lam``,
    price and trust rules), in words."""
    occ = "q" if fam.price == "absolute" else "max(0, q - qbar)"
    if fam.trust == "always":
        return f"1 + {fam.lam:g} {occ}"
    from torchnav.world.dial import SKILL_RANGE

    lo, hi = fam.skill_range
    ramp = "" if (lo, hi) == SKILL_RANGE else f" ({lo:g} to {hi:g})"
    if fam.skill_cells:
        ramp += f", earned over {fam.skill_cells:g} cells"
    return f"1 + {fam.lam:g} trust {occ}, trust from the prior's skill so far{ramp}"


def check_fusion(pool, fusion: str | None, own: str = "vote") -> None:
    """``fusion="max"`` over keyed covering genes learned under vote (``own``): refused, with the reason.

    Under pi_2 a weight only counts inside its action's camp, so a covering gene's vote 1 beats the naive
    seeds' vote (below 1, ``seed_margin``) whatever the weights. Under pi_1 the largest ``w * c`` wins,
    and the seeds' weights grow with every episode's credit while a covering gene's stays near
    ``w_cover``: the seed of pi_0's action outweighs every covering gene and the pool acts as pi_0."""
    kg = pool.keyed
    if fusion != "max" or own == "max" or kg is None or not bool(kg.alive.any()):
        return
    seeds = float(pool.weight[:, :3].max())
    cover = float(kg.weight[kg.alive].max())
    raise ConfigError("--fusion", f"max (pi_1) over this pool's keyed covering genes, learned under vote, would act "
                      f"exactly as pi_0: the largest w * c wins, and the naive seeds' weights (up to {seeds:.2f}) "
                      f"times their vote outweigh every covering gene (w <= {cover:.2f}, c = 1 at its key); "
                      f"evaluate it with its own rule ({own})")


def _domains(maps, recursive: bool) -> Iterable:
    """``maps`` as an iterable of Domains: a path or a list of paths (files or folders) is read with
    :func:`~torchnav.world.maps.load_many`, a DomainsConfig generated; anything else is taken as Domains
    (a generator stays lazy)."""
    from torchnav.world.sets import DomainsConfig

    if isinstance(maps, DomainsConfig):
        return maps.load()
    if isinstance(maps, (str, os.PathLike)) or (
            isinstance(maps, (list, tuple)) and maps and all(isinstance(m, (str, os.PathLike)) for m in maps)):
        from torchnav.world.maps import load_many

        return load_many(maps, recursive=recursive)
    return maps


def _batches(domains: Iterable) -> Iterable[list]:
    it = iter(domains)
    while batch := list(islice(it, MAPS_PER_BATCH)):
        yield batch


def _no_maps() -> ConfigError:
    return ConfigError("maps", "no maps to evaluate on (expected map files, folders, Domains or a DomainsConfig)")


def _planner_records(domains, env, device, rollout, progress) -> tuple[MapRecord, ...]:
    """A planner ``rollout(world, stats) -> (state, trajectory)`` over the maps, batch by batch; ``stats``
    may receive ``deviations [B]`` and ``fallbacks [B]``."""
    from torchnav.world.env import make_world
    from torchnav.world.metrics import domain_results

    out = []
    for batch in _batches(domains):
        world = make_world(batch, env, device)
        stats: dict = {}
        state, _ = rollout(world, stats)
        rows = domain_results(world, state)
        for key in ("deviations", "fallbacks"):
            for r, v in zip(rows, stats[key].tolist() if key in stats else ()):
                r[key] = int(v)
        out += [MapRecord.from_dict(r) for r in rows]
        if progress is not None:
            progress(len(batch))
    if not out:
        raise _no_maps()
    return tuple(out)


def _naive(domains, env, device, progress=None) -> Evaluation:
    from torchnav.world.planning import naive_rollout

    return Evaluation("naive", "naive", _planner_records(domains, env, device, lambda w, s: naive_rollout(w), progress), env)


def _pi_L(fam, domains, env, device, progress, generation) -> Evaluation:
    """The learned planner of the ``prior`` family ``fam`` alone."""
    recs = _planner_records(domains, env, device, lambda w, s: fam.rollout(w, stats=s), progress)
    return Evaluation("learned planner", "planner", recs, env, generation=generation, price=planner_price(fam))


def _pool_evals(pset, pool, domains, env, fusion, device, progress) -> list[tuple[MapRecord, ...]]:
    """Every pool of ``pool`` once on ``domains`` (one world): per pool its records."""
    from torchnav.policy.rollout import evaluate_pools

    if not domains:
        raise _no_maps()
    res = evaluate_pools(pset, pool, domains, env, fusion, device)
    if progress is not None:
        progress(len(domains))
    return [tuple(map(MapRecord.from_dict, r["domains"])) for r in res]


def _eval_run(run, source, domains, heldout, fusion, env, device, planner, baseline, progress) -> list[Evaluation]:
    if planner and run.cfg.prior is None:
        raise ConfigError("--prior", f"{source} has no learned prior (expected a run trained with a [prior] table, "
                          "e.g. --config transfer)")
    pset, train, held = run_predicates(run)
    if domains is not None:
        if heldout:
            raise ConfigError("--heldout", "cannot be combined with map files (evaluate on one or the other)")
        domains = list(domains)
    elif heldout and not held:
        raise ConfigError("--heldout", f"{source} has no held-out domains (heldout_domains.n = 0)")
    else:
        domains = held if heldout else train
    if planner and env is not None and env != run.cfg.env:
        raise ConfigError("--prior", f"{source} plans in its own world (vision={run.cfg.env.vision}, r="
                          f"{run.cfg.env.radius:g}, cap factor {run.cfg.env.cap_factor:g}); drop --vision, --radius "
                          "and --cap-factor or give those")
    env = env or run.cfg.env
    fam = pset.family("prior")
    if planner:
        return [_pi_L(fam, domains, env, device, progress, run.generation)]
    fusion = fusion or run.cfg.learn.fusion
    alone = None
    if fam is not None and run.pool.keyed is None and run.pool.shape[1] >= 6:
        # pi_L alone as one more pool: on each floor its robot and the pools' share the planner
        from torchnav.policy.genes import cat_pools, prior_pool

        alone_pool = prior_pool(pset, run.pool.shape[1], run.pool.device)
        if run.pool.predict is not None:  # beside an accuracy pool: pi_L's genes predict 0, the only action matched
            alone_pool = replace(alone_pool, predict=run.pool.predict[:1] * 0,
                                 doubt=None if run.pool.doubt is None else run.pool.doubt[:1] * 0)
        both = cat_pools([run.pool, alone_pool])
        *res, last = _pool_evals(pset, both, domains, env, fusion, device, progress)
        alone = Evaluation("learned planner", "planner", last, env, generation=run.generation, price=planner_price(fam))
    else:
        res = _pool_evals(pset, run.pool, domains, env, fusion, device, progress)
        if fam is not None:
            alone = _pi_L(fam, domains, env, device, progress, run.generation)
    out = []
    for p, (spec, recs) in enumerate(zip(run.cfg.pools, res)):
        gen = run.best[p]["generation"] + 1 if run.best is not None else run.generation
        out.append(Evaluation(spec.name, run.kind, recs, env, fusion, spec.potential, spec.M0, spec.dM,
                              run.best is not None, gen))
    if alone is not None:  # the learned heuristic alone, beside the pools that use it
        out.append(alone)
    if baseline:
        out.append(_naive(domains, env, device, progress))
    return out


def evaluate(target, maps=None, *, env: EnvConfig | None = None, fusion: str | None = None,
             unknown_cost: float | None = None, planner: bool = False, heldout: bool = False, best: bool = False,
             predicates=None, baseline: bool = False, name: str | None = None, recursive: bool = False,
             device="cpu", progress: Callable[[int], None] | None = None) -> list[Evaluation]:
    """Evaluate ``target`` once on every map; one :class:`Evaluation` per policy.

    Args:
        target: ``"naive"`` (pi_0), ``"cautious"`` (needs ``unknown_cost``), a
            :class:`~torchnav.policy.genes.GenePool`, a pool file, a run folder, a ``checkpoint.pt`` or a
            :class:`~torchnav.learn.runs.Run`.
        maps: Domains (a list, or any iterable: a generator is read batch by batch), a
            :class:`~torchnav.world.sets.DomainsConfig`, or map files and folders (a path or a list of
            paths). For a run, default its training domains (``heldout``: its held-out domains);
            otherwise required.
        env: the world settings (default: a run's own, else :class:`~torchnav.world.env.EnvConfig`).
        fusion: ``"vote"`` or ``"max"`` for pools (default: a run's own rule, else vote); max over keyed
            covering genes learned under vote is refused (:func:`check_fusion`).
        unknown_cost: ``K`` > 0, what an unknown cell costs the cautious planner.
        planner: a run's learned planner pi_L alone (the run needs a learned prior).
        heldout: a run on its held-out domains. best: a training run's best frozen pools.
        predicates: the :class:`~torchnav.policy.predicates.PredicateSet` of a GenePool (default: the
            one its ``spec`` names); refused for a pool file or a run, which carry their own.
        baseline: add pi_0 on the same maps as the last evaluation (``kind="naive"``).
        name: a pool's name (default: the pool file's path, or ``"pool"``).
        recursive: also read the maps in subfolders of folder ``maps``.
        device: the torch device. progress: called with the number of maps done after each batch.

    A run's pools come in its pool specs' order, then (a run with a learned prior) pi_L alone, which
    shares each floor with the pools. Bad input raises ConfigError naming the option.
    """
    from torchnav.learn.runs import Run, load_run
    from torchnav.policy.genes import GenePool

    if predicates is not None and not isinstance(target, GenePool):
        raise ConfigError("--predicates", "only for the built-in 'naive' pool (a pool file or a run carries its own "
                          "predicate set)")
    planner_name = isinstance(target, str) and target in ("naive", "cautious")
    of_run = not planner_name and not isinstance(target, GenePool) and (
        planner or isinstance(target, Run) or is_run(target))
    if not of_run:
        what = (f"the {target} planner" if planner_name else f"{name or 'pool'!r}" if isinstance(target, GenePool)
                else f"{target} (a pool file)")
        if planner:
            raise ConfigError("--prior", f"needs a run trained with a [prior] table, not {what}")
        if heldout:
            raise ConfigError("--heldout", "needs a run folder (its held-out domains); for a pool file or 'naive' "
                              "give the maps (files, or --n / --seed)")
        if best:
            raise ConfigError("--best", f"needs a training run folder (its best frozen pools), not {what}")
        if maps is None:
            raise ConfigError("maps", f"give the maps to evaluate {what} on (files, folders or Domains)")
        env = env or EnvConfig()
    if unknown_cost is not None and target != "cautious":
        raise ConfigError("--prior" if planner else "--unknown-cost",
                          "the learned planner prices unknown cells itself (drop --unknown-cost)" if planner else
                          "is for the cautious planner (target 'cautious')")
    domains = None if maps is None else _domains(maps, recursive)
    if planner_name:
        if target == "naive":
            return [_naive(domains, env, device, progress)]
        if unknown_cost is None:
            raise ConfigError("--unknown-cost", "the cautious planner needs unknown_cost (K > 0)")
        from torchnav.world.planning import cautious_rollout

        rollout = lambda w, s: cautious_rollout(w, unknown_cost, stats=s)  # noqa: E731
        return [Evaluation("cautious", "cautious", _planner_records(domains, env, device, rollout, progress), env,
                           price=f"{unknown_cost:g}")]
    if of_run:
        source = str(target.path if isinstance(target, Run) else target)
        run = target if isinstance(target, Run) else load_run(target, best=best)
        if best and run.best is None:
            raise ConfigError("--best", f"{run.path} was read without its best pools (load_run(..., best=True))")
        check_fusion(run.pool, fusion, run.cfg.learn.fusion)
        return _eval_run(run, source, domains, heldout, fusion, env, device, planner, baseline, progress)
    fusion, domains = fusion or "vote", list(domains)
    if isinstance(target, GenePool):
        pool, pset, name = target, predicates or pool_predicates(target), name or "pool"
    else:
        (pool, pset), name = read_pool(target, device), name or str(target)
    check_fusion(pool, fusion)
    P = pool.shape[0]
    out = [Evaluation(f"{name}[{p}]" if P > 1 else name, "pool", recs, env, fusion)
           for p, recs in enumerate(_pool_evals(pset, pool, domains, env, fusion, device, progress))]
    return out + ([_naive(domains, env, device, progress)] if baseline else [])


def evaluate_prior(target, maps=None, *, n: int | None = None, seed: int | None = None, every: int = 20,
                   device="cpu") -> dict:
    """A run's occupancy prior measured as a model (:func:`torchnav.learn.prior_quality.prior_quality`) on
    floors it never trained on, and per map the skill its planner computes as it drives
    (:func:`~torchnav.learn.prior_quality.planner_skill`): what ``torchnav prior`` prints.

    ``target``: a run folder, ``checkpoint.pt`` or :class:`~torchnav.learn.runs.Run` trained with a
    ``[prior]`` table. The floors: ``maps`` (domains or map files), else ``n`` office floors of ``seed``
    (either given; the other from the run's ``[heldout_domains]``), else the run's held-out domains.
    ``every``: a scoring memory every ``every`` steps of ``pi_0``. Returns a JSON-ready dict: ``run``,
    ``floors`` (what they are), ``trained_on`` (True where generated floors overlap ``[prior.domains]``),
    ``settings`` (the planner's), ``quality`` (:meth:`PriorQuality.to_dict`) and ``maps``: per map
    ``name, cells, base_rate, brier, skill, planner_skill, trust``."""
    from torchnav.learn.prior_quality import planner_skill, prior_quality, quality_snapshots
    from torchnav.learn.runs import Run, load_run
    from torchnav.world.dial import planner_settings
    from torchnav.world.office import office

    run = target if isinstance(target, Run) else load_run(target)
    source = str(run.path)
    if run.cfg.prior is None:
        raise ConfigError("RUN", f"{source} has no learned prior (expected a run trained with a [prior] table, "
                          "e.g. --config transfer)")
    if n is not None and n < 1:
        raise ConfigError("--n", f"must be >= 1, got {n}")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ConfigError("--every", f"must be an integer >= 1, got {every!r}")
    pset, _, held = run_predicates(run)
    fam, pc, hd = pset.family("prior"), run.cfg.prior, run.cfg.heldout_domains
    trained_on = False
    if maps is not None:
        domains, floors = list(maps), "the maps given"
    elif n is not None or seed is not None or not held:
        n = hd.n if n is None else n
        seed = (hd.seed if hd.n else 1) if seed is None else seed
        n = n or 200
        domains = office(n, seed=seed, height=hd.height, width=hd.width)
        floors = f"{n} office floors of seed {seed}"
        d = pc.domains
        trained_on = not d.paths and d.seed == seed and d.start < n and d.n > 0
    else:
        domains, floors = held, f"the run's {len(held)} held-out domains"
    if not domains:
        raise _no_maps()
    env = run.cfg.env
    quality = prior_quality(fam.model, quality_snapshots(domains, env, every, device))
    drive = planner_skill(fam.model, domains, env, fam.lam, fam.refresh, fam.price, device, fam.skill_range,
                          fam.skill_cells)
    per_map = [{"name": d.name, **{k: m[k] for k in ("cells", "base_rate", "brier", "skill")},
                "planner_skill": r["skill"], "trust": r["trust"]}
               for d, m, r in zip(domains, quality.maps, drive)]
    return {"run": source, "floors": floors, "trained_on": trained_on, "every": every,
            "settings": {**planner_settings(fam), "skill_range": list(fam.skill_range)},
            "quality": quality.to_dict(), "maps": per_map}


__all__ = ["Evaluation", "MAPS_PER_BATCH", "MapRecord", "as_json", "check_fusion", "deviation_rate", "evaluate",
           "evaluate_prior",
           "is_run", "naive_gene_pool", "office_maps", "planner_price", "pool_predicates", "pools_of", "read_pool",
           "run_predicates", "summary"]
