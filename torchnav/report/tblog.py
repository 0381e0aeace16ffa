"""TensorBoard logging for training runs (real event files under ``runs/<name>/``).

Only the trainer calls this module; library code returns metric dicts. Tags are namespaced:
``cost/mean/<pool>``, ``cost/std/<pool>``, ``cost_domain/<pool>/<domain>``, ``success/<pool>``,
``genes/live/<pool>``, ``genes/active/<pool>``, ``genes/weights/<pool>`` (histogram),
``learn/M/<pool>``, ``learn/credit_pos/<pool>``, ``learn/credit_neg/<pool>``,
``learn/deviation_rate/<pool>`` (share of steps whose action differed from pi_0),
``heldout/mean/<pool>``, ``heldout/success/<pool>`` (the frozen pool on the held-out domains),
``frozen/mean/<pool>``, ``frozen/success/<pool>``, ``frozen/best/<pool>`` (the frozen pool on the
training domains, and the best so far), ``frozen/reverted/<pool>`` (1 where an ``elitist`` run sent the
pool back to its best), ``frozen/start/<pool>`` (an ``elitist`` run's initial pool, logged at step 0), ``keyed/covering_genes/<pool>``,
``keyed/covered/<pool>``, ``keyed/cover_skipped/<pool>`` (and ``cover_looped``, ``cover_accepted``, ``cover_rejected``), ``perf/robot_steps_per_s``; text ``config`` and ``genes/<pool>``;
image ``paths/<pool>``. A run with a learned prior adds ``prior/loss``, ``prior/snapshots``, ``prior/seconds``
and, per epoch, ``prior/quality/*`` with the images ``prior/reliability`` and ``prior/floor``.
"""

from __future__ import annotations

import json
from pathlib import Path

from torchnav.files import atomic_write_json
from torchnav.policy.genes import describe
from torchnav.report.render import draw_domain, figure_rgb, new_figure


class RunLogger:
    """A :class:`torch.utils.tensorboard.SummaryWriter` with the run's tag layout.

    ``purge_step`` (on resume) drops events at or after that generation, so a run that died between
    logging and checkpointing leaves no duplicate points.
    """

    def __init__(self, run_dir, purge_step: int | None = None):
        from torch.utils.tensorboard import SummaryWriter  # local: tensorboard is heavy, loaded only for a run that logs

        self.run_dir = Path(run_dir)
        self.writer = SummaryWriter(log_dir=str(self.run_dir), purge_step=purge_step)

    def log_config(self, d: dict, hparams: bool = True) -> None:
        """The run's configuration ``d`` (a plain dict, e.g. ``learn.config.to_dict(cfg)``): a text
        table, the hparams plugin's table (unless ``hparams`` is False) and ``config.json`` beside the
        events."""
        flat = {}
        for k, v in d.items():
            if isinstance(v, dict):
                for k2, v2 in v.items():
                    flat[f"{k}.{k2}"] = v2
            elif k == "pools":
                flat["pools"] = ", ".join(f"{p['name']}:{p['potential']}" for p in v)
            else:
                flat[k] = v
        table = "| key | value |\n|---|---|\n" + "\n".join(f"| {k} | {json.dumps(v)} |" for k, v in flat.items())
        self.writer.add_text("config", table, 0)
        hp = {k: (v if isinstance(v, (int, float, str, bool)) else json.dumps(v)) for k, v in flat.items()}
        if hparams:
            self.writer.add_hparams(hp, {"hparam/final_mean_cost": 0.0}, run_name="hparams")
        atomic_write_json(d, self.run_dir / "config.json")

    def log_generation(self, m: dict, pool, names, pool_names, domain_names, age=None, stats=None) -> None:
        """Generation ``m["generation"]``'s scalars and histograms of ``pool``, and each pool's top genes as
        text (with their ages where ``age [P, S]``, the learner's statistics, is given)."""
        g = m["generation"]
        w = self.writer
        w.add_scalar("perf/robot_steps_per_s", m["robot_steps_per_s"], g)
        w.add_scalar("perf/seconds_per_generation", m["seconds"], g)
        for p, name in enumerate(pool_names):
            s = m["pools"][name]
            for key in ("mean", "std", "min", "max"):
                w.add_scalar(f"cost/{key}/{name}", s[f"{key}_cost"], g)
            w.add_scalar(f"success/{name}", s["success_rate"], g)
            for dn, c in zip(domain_names, s["costs"]):
                w.add_scalar(f"cost_domain/{name}/{dn}", c, g)
            w.add_scalar(f"genes/live/{name}", s["live"], g)
            w.add_scalar(f"genes/active/{name}", s["active"], g)
            alive = pool.alive[p]
            if bool(alive.any()):
                w.add_histogram(f"genes/weights/{name}", pool.weight[p][alive].detach().cpu().numpy(), g)
            w.add_scalar(f"learn/M/{name}", s["M"], g)
            w.add_scalar(f"learn/credit_pos/{name}", s["credit_pos"], g)
            w.add_scalar(f"learn/credit_neg/{name}", s["credit_neg"], g)
            if "deviation_rate" in s:
                w.add_scalar(f"learn/deviation_rate/{name}", s["deviation_rate"], g)
            if "heldout" in s:
                w.add_scalar(f"heldout/mean/{name}", s["heldout"]["mean_cost"], g)
                w.add_scalar(f"heldout/success/{name}", s["heldout"]["success_rate"], g)
            if "frozen" in s:
                w.add_scalar(f"frozen/mean/{name}", s["frozen"]["mean_cost"], g)
                w.add_scalar(f"frozen/success/{name}", s["frozen"]["success_rate"], g)
                w.add_scalar(f"frozen/best/{name}", s["best"]["mean_cost"], g)
            if "start" in s:
                w.add_scalar(f"frozen/start/{name}", s["start"]["mean_cost"], g)
            if "reverted" in s:
                w.add_scalar(f"frozen/reverted/{name}", float(s["reverted"]), g)
            for key in ("covering_genes", "covered", "cover_skipped", "cover_looped", "cover_accepted", "cover_rejected"):
                if key in s:
                    w.add_scalar(f"keyed/{key}/{name}", s[key], g)
            text = describe(pool, names, k=10, p=p, age=age, stats=stats)
            w.add_text(f"genes/{name}", "    " + text.replace("\n", "\n    "), g)

    def log_accuracy(self, m: dict, pool, stats, pool_names) -> None:
        """The accuracy rule's panels for generation ``m["generation"]``, per pool: the mean prediction
        error, the fitness, numerosity and error histograms, the mean action-set size, the GA events,
        subsumptions, children born and covering genes of its passes, and how often the frozen pool left
        ``pi_L`` on the training floors, in all and for each portfolio plan's action (``stats``: the :class:`~torchnav.learn.state.GeneStats`)."""
        g, w = m["generation"], self.writer
        for p, name in enumerate(pool_names):
            s = m["pools"][name]
            acc = s["accuracy"]
            alive = pool.alive[p]
            w.add_scalar(f"accuracy/error/{name}", acc["error"], g)
            w.add_scalar(f"accuracy/set_size/{name}", acc["set_size"], g)
            w.add_scalar(f"accuracy/numerosity/{name}", acc["numerosity"], g)
            for key in ("ga", "subsumed", "born", "covered"):
                w.add_scalar(f"accuracy/{key}/{name}", acc[key], g)
            w.add_scalar(f"accuracy/left_pi_L/{name}", s["left_pi_L"], g)
            for plan, share in s.get("left_for", {}).items():
                w.add_scalar(f"accuracy/left_for/{name}/{plan}", share, g)
            if bool(alive.any()):
                for key in ("fitness", "numerosity", "error"):
                    w.add_histogram(f"accuracy/{key}/{name}", getattr(stats, key)[p][: alive.shape[0]][alive].detach().cpu().float().numpy(), g)

    def log_paths(self, domains, results: dict, g: int) -> None:
        """A PNG per pool of its paths on ``domains``: ``results`` maps a pool name to an evaluation
        with trajectories (:func:`torchnav.policy.rollout.evaluate_pools` with ``record=True``)."""
        for name, r in results.items():
            fig = new_figure(figsize=(4 * len(domains), 4))
            axes = fig.subplots(1, len(domains), squeeze=False)[0]
            for i, d in enumerate(domains):
                traj = r["trajectory"][:, i].cpu().numpy()
                draw_domain(axes[i], d.occupied, d.start, d.goal, paths=[{"path": traj, "label": name}],
                            title=f"{d.name}: C = {r['domains'][i]['cost']:.2f}")
            fig.tight_layout()
            self.writer.add_image(f"paths/{name}", figure_rgb(fig), g, dataformats="HWC")

    def log_prior_quality(self, quality, example: dict | None, step: int) -> None:
        """The prior's scores on unseen floors after epoch ``step`` (a
        :class:`~torchnav.learn.prior_quality.PriorQuality`): scalars ``prior/quality/{brier, skill,
        cross_entropy, auc}`` and ``prior/quality/skill_distance_{lo}-{hi}``; images ``prior/reliability``
        (the calibration curve) and, with ``example`` (``memory, q, true [H, W]`` numpy arrays of one
        unseen floor's memory), ``prior/floor`` (what the robot knows, the prior's ``q``, the true map)."""
        w = self.writer
        for key in ("brier", "skill", "cross_entropy", "auc"):
            w.add_scalar(f"prior/quality/{key}", getattr(quality, key), step)
        for b in quality.by_distance:
            w.add_scalar(f"prior/quality/skill_distance_{b['lo']}-{b['hi'] or 'inf'}", b["skill"], step)
        fig = new_figure(figsize=(4, 4))
        ax = fig.subplots()
        pts = [b for b in quality.reliability if b["cells"]]
        ax.plot([0, 1], [0, 1], color="0.7", lw=1)
        ax.plot([b["mean_q"] for b in pts], [b["occupied"] for b in pts], "o-", color="C0")
        ax.set(xlim=(0, 1), ylim=(0, 1), xlabel="predicted occupancy q", ylabel="occupied share",
               title=f"epoch {step}: Brier skill {quality.skill:.3f}")
        fig.tight_layout()
        w.add_image("prior/reliability", figure_rgb(fig), step, dataformats="HWC")
        if example is not None:
            fig = new_figure(figsize=(12, 4))
            axes = fig.subplots(1, 3)
            for ax, (title, img, cmap) in zip(axes, (("memory", example["memory"], "gray_r"),
                                                     ("prior q", example["q"], "magma"),
                                                     ("true map", example["true"], "gray_r"))):
                ax.imshow(img, cmap=cmap, vmin=-1 if title == "memory" else 0, vmax=1, interpolation="nearest")
                ax.set(title=title, xticks=[], yticks=[])
            fig.tight_layout()
            w.add_image("prior/floor", figure_rgb(fig), step, dataformats="HWC")

    def flush(self) -> None:
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()
