"""Run folders: ``runs/<name>/`` of ``torchnav train`` and ``torchnav tune``, their checkpoints, and
reading any of them back for evaluation.

A training run holds ``checkpoint.pt`` (the whole training state, :data:`CHECKPOINT`), TensorBoard
events and ``config.json``; a tuning run holds ``pool.pt`` (the best round's pools, :data:`POOL_FILE`),
``history.json``, ``config.json``, events and ``tune-checkpoint.pt`` (the tuner's state after its last
finished round, :data:`TUNE_CHECKPOINT`). :func:`load_run` reads either (or a ``checkpoint.pt`` /
pool file given directly) into one :class:`Run` record. :func:`run_config` and :func:`open_run` start a
run the way ``torchnav train`` and ``tune`` do: every refusal before anything is written, and the folder
locked (:func:`lock_run_dir`) while the run works in it. Every file of a run gets the user's umask
(:mod:`torchnav.files`). Tested in ``tests/learn/test_runs.py`` (and through the CLI in
``tests/test_cli.py``).
"""

from __future__ import annotations

import json
import os
import shutil
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

from torchnav.errors import ConfigError
from torchnav.files import check_out, read_torch_file
from torchnav.learn.config import TrainConfig, from_dict, load_config, to_dict
from torchnav.learn.state import GeneStats, upgrade_checkpoint_v2
from torchnav.policy.genes import GenePool, POOL_FORMAT, pool_from_state_dict
from torchnav.world.sets import sets_shape

CHECKPOINT = "checkpoint.pt"
CKPT_FORMAT = "torchnav-checkpoint"
CKPT_VERSION = 3  # 2: the covering learner's ledger beside the pool; 3: the learning statistics beside it
POOL_FILE = "pool.pt"
TUNE_CHECKPOINT = "tune-checkpoint.pt"
TUNE_FORMAT = "torchnav-tune-checkpoint"
#: the checkpoint a run of each command keeps (what ``--resume`` continues from)
RUN_CHECKPOINTS = {"train": CHECKPOINT, "tune": TUNE_CHECKPOINT}


def check_run_name(name: str, field: str = "--name") -> str:
    """A run name is one plain folder name inside the runs folder: not empty, no path separator,
    not ``.`` or ``..`` (so ``--name ../escape`` cannot write outside ``runs/``)."""
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(field, "run name is empty (expected a folder name such as 'paper')")
    if name in (".", "..") or "/" in name or "\\" in name or name != name.strip():
        raise ConfigError(field, f"run name {name!r} must be a plain folder name inside the runs folder "
                          "(no '/', '..' or surrounding spaces)")
    return name


def load_checkpoint(path) -> dict:
    """Read and check a checkpoint file; a missing, truncated or foreign file, or one of another format
    version (an older torchnav's), raises ConfigError naming it."""
    ck = read_torch_file(path, "checkpoint", CKPT_FORMAT)
    if ck.get("version") == 2:  # ages in the pool: they move to the learning statistics
        ck = upgrade_checkpoint_v2(ck)
    if ck.get("version") != CKPT_VERSION:
        raise ConfigError("checkpoint.version", f"is {ck.get('version')!r}; this torchnav reads version {CKPT_VERSION} "
                          "(the run was made by an older torchnav: train it again)", str(path))
    return ck


def load_tune_checkpoint(run_dir) -> dict:
    """Read and check a tuning run's ``tune-checkpoint.pt``; a missing, truncated or foreign file raises
    ConfigError naming it."""
    return read_torch_file(Path(run_dir) / TUNE_CHECKPOINT, "tune checkpoint", TUNE_FORMAT)


def check_resumable(cfg: TrainConfig, saved: TrainConfig, run_dir, free: tuple[str, ...] = ()) -> TrainConfig:
    """``cfg`` if it equals the checkpoint's config ``saved``, except the top-level fields ``free`` (e.g.
    ``generations``, which a training run may raise to run longer); else ConfigError naming the first
    field that differs."""
    a, b = to_dict(cfg), to_dict(saved)
    for key in free:
        a.pop(key), b.pop(key)
    if a != b:
        diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        raise ConfigError(diff[0], f"differs from the checkpoint's config in {run_dir} (resume needs the same config)")
    return cfg


def check_run_dir(run_dir, resume: bool, overwrite: bool) -> Path:
    """Raise ConfigError unless :func:`prepare_run_dir` would succeed; touches nothing.

    An existing, non-empty run needs ``resume`` or ``overwrite``; the two together are refused;
    ``resume`` needs an existing run.
    """
    run_dir = Path(run_dir)
    if resume and overwrite:
        raise ConfigError("--resume", "cannot be combined with --overwrite (continue the run, or replace it)")
    if run_dir.exists() and not run_dir.is_dir():
        raise ConfigError("--name", f"{run_dir} exists and is not a folder")
    exists = run_dir.exists() and any(run_dir.iterdir())
    if exists and not (resume or overwrite):
        raise ConfigError("--name", f"run {run_dir} already exists (use --resume to continue or --overwrite to replace it)")
    if resume and not exists:
        raise ConfigError("--resume", f"no run at {run_dir} to resume")
    return run_dir


def lock_run_dir(run_dir, command: str):
    """Hold an exclusive lock on the run folder ``run_dir`` while ``torchnav COMMAND`` works in it (train,
    tune, sweep); returns the open lock file, whose ``close()`` (or the process's end) releases it.

    The lock is the file ``.NAME.lock`` beside the folder (which ``--overwrite`` removes), holding
    ``torchnav COMMAND`` and the process id. A second start on the same folder (the same ``--name``
    twice, or a ``--resume`` of a run still training) raises ConfigError saying who holds it, before
    anything is read or written. Where ``fcntl`` is missing (Windows) nothing is locked.
    """
    run_dir = Path(run_dir)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    f = open(run_dir.parent / f".{run_dir.name}.lock", "a+")  # "a+": the holder's line is kept until we hold it
    try:
        import fcntl
    except ImportError:
        return f
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder, _, pid = f.read().partition("\n")
        f.close()
        raise ConfigError("--name", f"another {holder or 'torchnav process'} is running in {run_dir} (pid "
                          f"{pid.strip() or '?'}: wait for it, or stop it before --resume)") from None
    f.truncate(0)
    f.write(f"torchnav {command}\n{os.getpid()}\n")
    f.flush()
    return f


def check_resume(run_dir, command: str) -> None:
    """``--resume`` of ``torchnav COMMAND`` (``train``, ``tune``) needs its own checkpoint in ``run_dir``
    (:data:`RUN_CHECKPOINTS`): a folder of the other command, of an older torchnav, or of a run that
    never finished a generation raises ConfigError rather than being started again in place."""
    ckpt = RUN_CHECKPOINTS[command]
    if not (Path(run_dir) / ckpt).exists():
        raise ConfigError("--resume", f"{run_dir} has no {ckpt} to resume "
                          f"(not a {command} run, or none of it finished; use --overwrite to start again)")


def prepare_run_dir(run_dir, resume: bool, overwrite: bool) -> Path:
    """Make ``run_dir`` ready for a run (see :func:`check_run_dir` for what is refused): an existing
    run is kept with ``resume`` and cleared with ``overwrite``; a new one is created."""
    run_dir = check_run_dir(run_dir, resume, overwrite)
    if run_dir.exists() and any(run_dir.iterdir()) and overwrite:
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    return run_dir


def run_config(command: str, path, overrides=(), name: str | None = None, runs="runs", resume: bool = False,
               overwrite: bool = False) -> tuple[TrainConfig, Path]:
    """``(config, run folder)`` of a ``torchnav COMMAND`` run (``train``, ``tune``): the run file ``path`` with
    ``overrides`` (``KEY=VALUE`` strings, as ``--set``), named ``name`` (default: the config's; a plain
    folder name) inside the folder ``runs``. Writes nothing; raises ConfigError for a bad name, a folder
    that cannot be written, an existing run without ``resume`` or ``overwrite`` (:func:`check_run_dir`),
    a ``resume`` without the command's own checkpoint (:func:`check_resume`), and a training run of no
    generations (it would train nothing and write no checkpoint to evaluate or resume)."""
    cfg = load_config(path, list(overrides))
    if command == "train" and cfg.generations < 1:
        raise ConfigError("generations", f"is {cfg.generations}: torchnav train needs at least 1 (a run of 0 "
                          "generations trains nothing and writes no checkpoint to evaluate or resume)")
    name = check_run_name(name if name is not None else cfg.name, "--name" if name is not None else "name")
    run_dir = check_out(Path(runs) / name, "--runs", folder=True)
    check_run_dir(run_dir, resume, overwrite)
    if resume:
        check_resume(run_dir, command)
    return replace(cfg, name=name), run_dir


@contextmanager
def open_run(learner, cfg: TrainConfig, run_dir, command: str, resume: bool = False, overwrite: bool = False):
    """The learner of a run, in its locked folder: ``with open_run(Trainer, cfg, run_dir, "train") as tr``.

    The folder is locked first (:func:`lock_run_dir`: a second start on it raises ConfigError), then the
    learner made (``learner.resume(run_dir, cfg)`` with ``resume``, else ``learner(cfg, run_dir)``: it checks
    the config and loads the maps, writing nothing), then the folder prepared (:func:`prepare_run_dir`:
    kept, cleared with ``overwrite``, or created). The lock is released when the block ends.
    """
    with lock_run_dir(run_dir, command):
        made = learner.resume(run_dir, cfg) if resume else learner(cfg, run_dir)
        prepare_run_dir(run_dir, resume, overwrite)
        yield made


@dataclass
class Run:
    """A run read back from disk.

    Attributes:
        path: the folder (or file) it was read from.
        kind: ``"train"`` (a checkpoint) or ``"tune"`` (a tuner's ``pool.pt`` + ``config.json``).
        cfg: the run's :class:`~torchnav.learn.config.TrainConfig`.
        pool: the pools (``P`` = the run's pool specs, in order).
        generation: generations trained (train) or rounds run (tune).
        history: per-generation (per-round) metric dicts.
        best: with ``best=True``, per pool ``{"generation", "mean_cost", "success_rate"}`` of the best frozen
            pool (the pool as it was after that generation, 0-based); else None.
        checkpoint: the raw checkpoint dict (train runs; :meth:`Trainer.resume` continues from it).
    """

    path: Path
    kind: str
    cfg: TrainConfig
    pool: GenePool
    generation: int
    history: list
    checkpoint: dict | None = None
    best: list | None = None

    @property
    def pool_names(self) -> list[str]:
        return [s.name for s in self.cfg.pools]

    @property
    def gene_stats(self) -> GeneStats | None:
        """The learning statistics of :attr:`pool` (ages, strengths, ...; a training run's checkpoint keeps
        them, for its last pools and, with ``best``, its best ones); None for a tuning run."""
        ck = self.checkpoint or {}
        sd = ck.get("best_stats") if self.best is not None else ck.get("gene_stats")
        return None if sd is None else GeneStats.from_state_dict(sd, self.pool, str(self.path))

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``: the common shape of the run's training and held-out floors (its predicate set's)."""
        return sets_shape(self.cfg.train_domains, self.cfg.heldout_domains)

    def predicate_set(self, shape: tuple[int, int] | None = None):
        """The run's predicate set for ``shape = (H, W)`` (default :attr:`shape`), with its trained prior
        network when it has one."""
        pset = self.cfg.predicate_set(shape or self.shape)
        if pset.family("prior") is not None:
            state = (self.checkpoint or {}).get("prior")
            if state is None or not (self.checkpoint or {}).get("prior_ready", False):
                raise ConfigError("prior", f"{self.path} has no trained prior yet (the run stopped before its "
                                  "network was trained; resume it with torchnav train --resume)")
            load_prior_weights(pset, state, str(self.path))
        return pset


def load_prior_weights(pset, state: dict, source: str | None = None) -> None:
    """Load a trained prior network (a ``prior`` family ``state_dict``, as in a checkpoint) into ``pset``;
    a set without the family, or weights of another shape, raise ConfigError naming ``source``."""
    fam = pset.family("prior")
    if fam is None:
        raise ConfigError("prior", "the predicate set has no learned family to load a prior into", source)
    try:
        fam.load_state_dict(state)
    except (RuntimeError, KeyError) as e:
        raise ConfigError("prior", f"the saved prior does not fit this network ({str(e).splitlines()[0]}); "
                          "expected the same [prior] channels", source) from None
    fam.model.eval()


def _read_json(path: Path, what: str):
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ConfigError(what, f"cannot read {path}: {e}") from None


def load_run(path, best: bool = False) -> Run:
    """Read a run folder of either kind, or a ``checkpoint.pt`` given directly.

    ``best``: a training run's best frozen pools (the lowest frozen training cost at an evaluation,
    kept in the checkpoint by the trainer) instead of its last ones. Anything else raises ConfigError
    saying what was expected.
    """
    path = Path(path)
    if path.is_file() or (path / CHECKPOINT).exists():
        ck = load_checkpoint(path if path.is_file() else path / CHECKPOINT)
        folder = path.parent if path.is_file() else path
        cfg = from_dict(ck["config"], source=str(path))
        pool = pool_from_state_dict(ck["pool"], source=str(path))
        chosen = None
        if best:
            if ck.get("best_pool") is None:
                raise ConfigError("--best", f"{path} keeps no best pool (no frozen evaluation yet: frozen_every = 0, or "
                                  "no evaluated generation)")
            pool, chosen = pool_from_state_dict(ck["best_pool"], source=str(path)), list(ck["best"])
        return Run(folder, "train", cfg, pool, int(ck["generation"]), list(ck["history"]), ck, chosen)
    if (path / POOL_FILE).exists():
        if best:
            raise ConfigError("--best", f"{path} is a tuning run: its {POOL_FILE} already holds the best round")
        cfg = from_dict(_read_json(path / "config.json", "config.json"), source=str(path / "config.json"))
        obj = read_torch_file(path / POOL_FILE, "pool", POOL_FORMAT)
        pool = pool_from_state_dict(obj["pool"], source=str(path / POOL_FILE))
        hist = _read_json(path / "history.json", "history.json") if (path / "history.json").exists() else []
        return Run(path, "tune", cfg, pool, len(hist), hist)
    if path.is_dir():
        raise ConfigError("run", f"{path} is not a run folder (expected {CHECKPOINT} from torchnav train or "
                          f"{POOL_FILE} + config.json from torchnav tune)")
    raise ConfigError("run", f"no such run folder or checkpoint: {path}")
