"""Running a sweep on Ray Tune: every trial a normal training run in ``runs/<sweep>/<trial>/``.

The only module of torchnav that imports Ray (the ``[sweep]`` extra), and only inside its functions,
so that ``torchnav sweep`` can check a sweep file, and say which extra is missing, without it.

What Ray does here, and what is left to it: the scheduling (one trial per ``cpus_per_trial`` CPUs of a
local Ray, or of a cluster given by ``address``), the retry of a crashed trial or a killed worker
(``max_failures``), the experiment's state (``runs/<sweep>/ray/``, which ``--resume`` restores after
the driver died) and the collection of each trial's reported result (the table's only source). What a
trial adds: it continues from its own ``checkpoint.pt`` when one is there (a retried or resumed trial
goes on from its last finished generation, with the results of an uninterrupted run), and it reports
its final pools' evaluation (:func:`torchnav.sweep.table` documents the record).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
import traceback
from pathlib import Path

from torchnav.errors import ConfigError
from torchnav.files import atomic_write_json

TUNE_DIR = "ray"  # runs/<sweep>/ray/: Ray Tune's experiment state
PLAN = "sweep.json"  # runs/<sweep>/sweep.json: the sweep's trials, as checked before the start
RESULTS = "results"  # runs/<sweep>/results.csv and results.json
ATTEMPT = "attempt.json"  # runs/<sweep>/<trial>/attempt.json: the trial's starts, its pid, their wall time


def import_ray():
    """``(ray, ray.tune)``, or a ConfigError naming the extra that brings them."""
    try:
        import ray
        from ray import tune
    except ImportError:
        raise ConfigError("sweep", "needs Ray Tune, which is not installed: pip install -e \".[sweep]\" "
                          "(from a source tree) or pip install \"torchnav[sweep]\"") from None
    return ray, tune


# ---------------------------------------------------------------------------------------------- trial
def read_attempt(run_dir: Path) -> dict:
    """The trial's ``attempt.json``: ``{"attempt": its starts, "pid": the last one's process, "before_s":
    the wall time of the attempts before the last, "last_s": the last one's so far}`` (zeros, pid None,
    before the first start; a file of an older torchnav without the times counts them as 0)."""
    try:
        rec = json.loads((run_dir / ATTEMPT).read_text())
        return {"attempt": int(rec["attempt"]), "pid": rec.get("pid"), "before_s": float(rec.get("before_s", 0.0)),
                "last_s": float(rec.get("last_s", 0.0))}
    except (OSError, ValueError, KeyError, TypeError):
        return {"attempt": 0, "pid": None, "before_s": 0.0, "last_s": 0.0}


def start_attempt(run_dir: Path) -> dict:
    """Count this start of a trial in ``attempt.json`` and return its record (:func:`read_attempt`): the
    earlier attempts' time is added up into ``before_s`` (a killed attempt counts up to its last
    :func:`clock`, the end of its last finished generation); a trial without a checkpoint starts afresh."""
    from torchnav.learn.runs import CHECKPOINT, prepare_run_dir

    old = read_attempt(run_dir)
    if not (run_dir / CHECKPOINT).exists():
        prepare_run_dir(run_dir, resume=False, overwrite=True)  # nothing finished: no half-written events kept
    rec = {"attempt": old["attempt"] + 1, "pid": os.getpid(), "before_s": old["before_s"] + old["last_s"], "last_s": 0.0}
    atomic_write_json(rec, run_dir / ATTEMPT)
    return rec


def clock(run_dir: Path, attempt: dict, elapsed: float) -> None:
    """Record ``elapsed``, the wall seconds of this attempt so far, in ``attempt`` and ``attempt.json``
    (after each generation and when the attempt ends or raises), so that a retry adds it up."""
    attempt["last_s"] = elapsed
    atomic_write_json(attempt, run_dir / ATTEMPT)


def _write_hparams(run_dir: Path, trial: dict, record: dict) -> None:
    """TensorBoard's HParams view of the sweep: the trial's setting and seeds, and its final costs."""
    from torch.utils.tensorboard import SummaryWriter

    hp = {k: (v if isinstance(v, (int, float, str, bool)) else json.dumps(v))
          for k, v in {**trial["values"], **trial["seeds"], "setting": trial["setting"]}.items()}
    metrics = {"sweep/wall_s": record["wall_s"], "sweep/wall_s_last": record["wall_s_last"]}
    for pool, r in record["pools"].items():
        for split in ("train", "heldout"):
            if r.get(split):
                metrics[f"sweep/{split}_cost/{pool}"] = r[split]["mean_cost"]
                metrics[f"sweep/{split}_success/{pool}"] = r[split]["success_rate"]
    shutil.rmtree(run_dir / "hparams", ignore_errors=True)  # a rerun replaces its session
    hdir = run_dir / "hparams"
    with SummaryWriter(log_dir=str(hdir)) as w:
        w.add_hparams(hp, metrics, run_name=".")


def _finished_record(run_dir: Path) -> dict | None:
    """The record of a trial that already finished (its ``result.json``), else None."""
    try:
        rec = json.loads((run_dir / "result.json").read_text())
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) and rec.get("status") == "finished" else None


def run_trial(config: dict, plan: dict) -> None:
    """Ray Tune's trainable: train the trial ``config["trial"]`` of ``plan`` (:data:`PLAN`'s content plus
    ``dir``, the sweep folder), report each generation, then its final record."""
    import torch
    from ray import tune

    from torchnav.learn.config import from_dict
    from torchnav.learn.runs import CHECKPOINT
    from torchnav.learn.train import Trainer
    from torchnav.world.metrics import summarize

    t0 = time.perf_counter()
    trial = plan["trials"][config["trial"]]
    run_dir = Path(plan["dir"]) / trial["name"]
    done = _finished_record(run_dir)
    if done is not None:  # finished before the driver died: report its record, run nothing
        tune.report({"generation": done["generations"], "finished": True, "record": done})
        return
    threads = max(1, int(plan["cpus_per_trial"]))
    torch.set_num_threads(threads)  # and numba's kernels (NUMBA_NUM_THREADS, below): one trial per CPU share
    attempt = start_attempt(run_dir)

    def generation(m):
        clock(run_dir, attempt, time.perf_counter() - t0)
        tune.report({"generation": m["generation"] + 1, "finished": False})

    try:
        cfg = from_dict(trial["config"], source=str(run_dir))
        tr = Trainer.resume(run_dir, cfg) if (run_dir / CHECKPOINT).exists() else Trainer(cfg, run_dir)
        tr.log_hparams = False  # the sweep writes the trial's HParams session, with its results, at the end
        tr.train(callback=generation)
        pools = {}
        train = tr.evaluate(tr.train_domains)
        held = tr.evaluate(tr.heldout_domains) if tr.heldout_domains else None
        for spec in cfg.pools:
            pools[spec.name] = {"train": summarize(train[spec.name]["domains"]),
                                "heldout": summarize(held[spec.name]["domains"]) if held else None}
    finally:
        clock(run_dir, attempt, time.perf_counter() - t0)
    record = {"trial": trial["name"], "setting": trial["setting"], "replicate": trial["replicate"],
              "status": "finished", "attempts": attempt["attempt"], **wall_times(attempt),
              "generations": tr.generation, "error": None, "pools": pools}
    _write_hparams(run_dir, trial, record)
    atomic_write_json(record, run_dir / "result.json")
    tune.report({"generation": tr.generation, "finished": True, "record": record})


def _trial_name(trial) -> str:
    return trial.config["trial"]


def wall_times(attempt: dict) -> dict:
    """A record's wall times from an :func:`read_attempt` record: ``wall_s`` all attempts' seconds,
    ``wall_s_last`` the last attempt's (both None before the first start)."""
    if attempt["attempt"] == 0:
        return {"wall_s": None, "wall_s_last": None}
    return {"wall_s": attempt["before_s"] + attempt["last_s"], "wall_s_last": attempt["last_s"]}


# --------------------------------------------------------------------------------------------- driver
def _payload(plan: dict, sweep_dir: Path) -> dict:
    """What every trial receives: the plan, its trials by name, and the sweep folder."""
    return {**plan, "dir": str(sweep_dir.resolve()), "trials": {t["name"]: t for t in plan["trials"]}}


def _trainable(tune, payload: dict):
    return tune.with_resources(tune.with_parameters(run_trial, plan=payload), {"cpu": payload["cpus_per_trial"]})


def _error_line(err) -> str:
    """The last line of a trial's exception (Ray wraps it with the worker's traceback)."""
    text = "".join(traceback.format_exception_only(type(err), err)) if isinstance(err, BaseException) else str(err)
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else type(err).__name__


def _records(grid, plan: dict, sweep_dir: Path) -> list[dict]:
    """One record per trial of ``plan``, in its order, from Tune's results ``grid`` (None: no Tune state
    saved yet); a trial Tune has not recorded as finished but whose ``result.json`` is there (it finished
    after Tune's last save) is finished."""
    got = {}
    for res in grid or ():
        name = (res.config or {}).get("trial")
        if name is None:
            continue
        rec = (res.metrics or {}).get("record")
        if res.error is None and rec is not None:
            got[name] = rec
        elif res.error is not None:
            got[name] = _unfinished(name, plan, sweep_dir, "failed", _error_line(res.error))
    out = []
    for name in plan["trials"]:
        rec = got.get(name)
        if rec is None or rec["status"] != "finished":
            rec = _finished_record(sweep_dir / name) or rec
        out.append(rec or _unfinished(name, plan, sweep_dir, "unfinished", "not finished (torchnav sweep --resume)"))
    return out


def _unfinished(name: str, plan: dict, sweep_dir: Path, status: str, error: str) -> dict:
    t, a = plan["trials"][name], read_attempt(sweep_dir / name)
    return {"trial": name, "setting": t["setting"], "replicate": t["replicate"], "status": status,
            "attempts": a["attempt"], **wall_times(a), "generations": None, "error": error, "pools": {}}


def _quiet_env() -> None:
    # no CSV/TBX loggers of Tune's own; its JSON logger is passed to the Tuner (run_sweep): Tune's results
    # (ResultGrid, ExperimentAnalysis) read each trial's ray/TRIAL/result.json and warn "Failed to fetch
    # metrics" for every trial without it
    os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # Tune's older, quiet output at verbose = 0
    os.environ.setdefault("RAY_CHDIR_TO_TRIAL_DIR", "0")  # trials run in the driver's working folder
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "100")
    # Ctrl-C reaches torchnav (exit 130 and the resume command) instead of Tune's own graceful stop
    os.environ.setdefault("TUNE_DISABLE_SIGINT_HANDLER", "1")


def _worker_env(plan: dict) -> dict:
    """The environment of Ray's workers: numba's and OpenMP's threads sized to a trial's CPUs (numba
    otherwise starts one thread per core of the node in every trial), idle OpenMP threads asleep,
    trials in the driver's folder."""
    n = str(max(1, int(plan["cpus_per_trial"])))
    return {"OMP_WAIT_POLICY": "PASSIVE", "RAY_CHDIR_TO_TRIAL_DIR": "0", "NUMBA_NUM_THREADS": n, "OMP_NUM_THREADS": n}


def run_sweep(plan: dict, sweep_dir: Path, address: str | None = None, cpus: int | None = None,
              resume: bool = False, echo=print) -> list[dict]:
    """Run (or, with ``resume``, finish) the sweep ``plan`` (:data:`PLAN`'s content) in ``sweep_dir``.

    ``address``: an existing Ray cluster (``auto``, ``ray://host:port``); None starts a local Ray with
    ``cpus`` CPUs (None: all). Returns one record per trial, in the plan's order. A trial that crashes
    is retried ``max_failures`` times, then recorded as failed; the others go on.
    """
    _quiet_env()
    ray, tune = import_ray()
    from ray.tune import Callback
    from ray.tune.logger import JsonLoggerCallback

    class Echo(Callback):
        def on_trial_result(self, iteration, trials, trial, result, **info):
            if result.get("finished"):
                rec = result["record"]
                costs = "  ".join(f"{p} {r['train']['mean_cost']:.3f}" + (f" h{r['heldout']['mean_cost']:.3f}"
                                                                         if r.get("heldout") else "")
                                  for p, r in rec["pools"].items())
                took = f"{rec['wall_s']:.0f} s" + (f" ({rec['attempts']} attempts, the last {rec['wall_s_last']:.0f} s)"
                                                   if rec["attempts"] > 1 and rec.get("wall_s_last") is not None else "")
                echo(f"trial {rec['trial']} finished in {took}: C {costs}")

        def on_trial_recover(self, iteration, trials, trial, **info):
            echo(f"trial {_trial_name(trial)} crashed; retrying it from its last checkpoint")

        def on_trial_error(self, iteration, trials, trial, **info):
            echo(f"trial {_trial_name(trial)} failed (no retry left)")

    payload = _payload(plan, sweep_dir)
    trainable = _trainable(tune, payload)
    started = not ray.is_initialized()
    if started:
        # address "local": always a new local Ray of this sweep's own, even beside another one
        kw = {"num_cpus": cpus} if address is None else {}
        ray.init(address=address or "local", include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR,
                 configure_logging=True, runtime_env={"env_vars": _worker_env(plan)}, **kw)
    try:
        path = sweep_dir.resolve() / TUNE_DIR
        if resume and tune.Tuner.can_restore(str(path)):
            tuner = tune.Tuner.restore(str(path), trainable, resume_unfinished=True, resume_errored=True)
        else:
            tuner = tune.Tuner(
                trainable,
                param_space={"trial": tune.grid_search([t["name"] for t in plan["trials"]])},
                tune_config=tune.TuneConfig(trial_name_creator=_trial_name, trial_dirname_creator=_trial_name),
                run_config=tune.RunConfig(name=TUNE_DIR, storage_path=str(sweep_dir.resolve()), verbose=0,
                                          failure_config=tune.FailureConfig(max_failures=plan["max_failures"]),
                                          callbacks=[Echo(), JsonLoggerCallback()]))
        grid = tuner.fit()
        return _records(grid, payload, sweep_dir)
    finally:
        if started:
            ray.shutdown()


def sweep_records(sweep_dir: Path) -> list[dict]:
    """The records of a sweep folder's trials, from Ray Tune's saved state and, where that is older
    than a trial's end, the trial's ``result.json`` (nothing runs)."""
    _quiet_env()
    ray, tune = import_ray()
    plan = read_plan(sweep_dir)
    path = sweep_dir.resolve() / TUNE_DIR
    payload = _payload(plan, sweep_dir)
    grid = None
    if tune.Tuner.can_restore(str(path)):  # else the driver died before Tune's first save
        grid = tune.Tuner.restore(str(path), _trainable(tune, payload)).get_results()
    return _records(grid, payload, sweep_dir)


def read_plan(sweep_dir: Path) -> dict:
    """``runs/<sweep>/sweep.json``, or a ConfigError saying what is missing."""
    f = Path(sweep_dir) / PLAN
    try:
        return json.loads(f.read_text())
    except FileNotFoundError:
        raise ConfigError("sweep", f"{sweep_dir} is not a sweep folder (no {PLAN}; expected runs/NAME of torchnav "
                          "sweep)") from None
    except (OSError, json.JSONDecodeError) as e:
        raise ConfigError("sweep", f"cannot read {f}: {e}") from None


# ---------------------------------------------------------------------------------------------- driver
def plan_sweep(spec, name: str | None = None, runs="runs", address: str | None = None, cpus: int | None = None,
               resume: bool = False, overwrite: bool = False) -> tuple[dict, Path]:
    """``(plan, sweep folder)`` of ``torchnav sweep``: the sweep file ``spec`` (:func:`torchnav.sweep.spec.load_sweep`)
    named ``name`` (default: the file's name) inside the folder ``runs``. Writes nothing; raises ConfigError for
    ``cpus`` beside a cluster ``address`` (it has its own), ``cpus < 1``, trials that need more CPUs than the
    local Ray has, a bad name or folder (:func:`torchnav.learn.runs.check_run_dir`), a ``resume`` whose file
    gives other trials than the folder's plan, and a missing ``[sweep]`` extra."""
    from torchnav.files import check_out
    from torchnav.learn.runs import check_run_dir, check_run_name

    if address is not None and cpus is not None:
        raise ConfigError("--cpus", "is for a local Ray; a cluster (--address) has its own CPUs")
    if cpus is not None and cpus < 1:
        raise ConfigError("--cpus", f"must be >= 1, got {cpus}")
    if address is None and spec.cpus_per_trial > (cpus or os.cpu_count() or 1):
        raise ConfigError("cpus_per_trial", f"is {spec.cpus_per_trial:g}, more than the local Ray's "
                          f"{cpus or os.cpu_count()} CPUs (--cpus): no trial could start", str(spec.source))
    name = check_run_name(name if name is not None else spec.name, "--name" if name else "name")
    sweep_dir = check_out(Path(runs) / name, "--runs", folder=True)
    check_run_dir(sweep_dir, resume, overwrite)
    plan = spec.to_dict() | {"name": name}
    if resume:
        saved = read_plan(sweep_dir)
        if [(t["name"], t["config"]) for t in saved["trials"]] != [(t["name"], t["config"]) for t in plan["trials"]]:
            raise ConfigError("--resume", f"the sweep file gives other trials than the sweep in {sweep_dir} "
                              "(resume needs the same sweep file and base config)")
    import_ray()  # the missing extra is named before anything is written
    return plan, sweep_dir


def drive_sweep(plan: dict, sweep_dir: Path, address: str | None = None, cpus: int | None = None,
                resume: bool = False, overwrite: bool = False, echo=print) -> list[dict]:
    """Run the sweep ``plan`` (:func:`plan_sweep`) in ``sweep_dir``, locked while it runs (a second driver
    raises ConfigError: :func:`torchnav.learn.runs.lock_run_dir`): the folder kept (``resume``), cleared
    (``overwrite``) or made, the plan written to :data:`PLAN`, a line to ``echo``, the trials run
    (:func:`run_sweep`), and the table written to :data:`RESULTS` ``.csv`` and ``.json``. Returns the trials'
    records."""
    from torchnav.files import atomic_write_text
    from torchnav.learn.runs import lock_run_dir, prepare_run_dir
    from torchnav.sweep.table import sweep_table, to_csv, to_json

    with lock_run_dir(sweep_dir, "sweep"):
        prepare_run_dir(sweep_dir, resume, overwrite)
        atomic_write_json(plan, sweep_dir / PLAN)
        where = address or f"a local Ray ({cpus or os.cpu_count()} CPUs)"
        echo(f"sweep {plan['name']}: {len(plan['trials'])} trials on {where}, {plan['cpus_per_trial']:g} CPU(s) each; "
             f"runs in {sweep_dir}/ (TensorBoard: tensorboard --logdir {sweep_dir})")
        records = run_sweep(plan, sweep_dir, address=address, cpus=cpus, resume=resume, echo=echo)
    table, _ = sweep_table(plan, records)
    atomic_write_text(to_csv(table), sweep_dir / f"{RESULTS}.csv")
    atomic_write_json(to_json(table, records, plan["name"]), sweep_dir / f"{RESULTS}.json")
    return records


__all__ = ["ATTEMPT", "PLAN", "RESULTS", "TUNE_DIR", "clock", "drive_sweep", "import_ray", "plan_sweep", "read_attempt",
           "read_plan", "run_sweep", "run_trial", "start_attempt", "sweep_records", "wall_times"]
