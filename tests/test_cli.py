"""The command line at a tiny size: most commands run in-process through ``torchnav.cli.main`` (the
same code path as the console script, without an interpreter start per call); a few run as real
subprocesses (``subprocess_=True``: the console entry point, exit codes, terminals)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from conftest import REPO, SHARED_MAPS, require_ray_tune

ENV = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")


class Done:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def run(*args, cwd=None, ok=True, subprocess_=False):
    """``torchnav ARGS`` from ``cwd`` (default the repository): ``.returncode``, ``.stdout``, ``.stderr``."""
    if subprocess_:
        p = subprocess.run([sys.executable, "-m", "torchnav", *args], capture_output=True, text=True, env=ENV,
                           cwd=cwd or REPO, timeout=600)
    else:
        import contextlib
        import io

        from torchnav.cli import main

        out, err = io.StringIO(), io.StringIO()
        here = os.getcwd()
        os.chdir(cwd or REPO)
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    rc = main(list(args))
                except SystemExit as e:  # argparse's own errors and --help
                    rc = e.code if isinstance(e.code, int) else 2
        finally:
            os.chdir(here)
        p = Done(rc, out.getvalue(), err.getvalue())
    if ok:
        assert p.returncode == 0, p.stderr
    return p


def test_naive_json_and_table():
    out = json.loads(run("naive", "--n", "3", "--json", subprocess_=True).stdout)
    assert [d["name"] for d in out["domains"]] == ["office-s0-00", "office-s0-01", "office-s0-02"]
    for d in out["domains"]:
        assert set(d) == {"name", "pstar", "length", "cost", "success"}
        assert abs(d["cost"] - d["length"] / d["pstar"]) < 1e-12 and d["success"]
    s = out["summary"]
    assert set(s) == {"mean_cost", "std_cost", "min_cost", "max_cost", "success_rate"}
    assert s["min_cost"] <= s["mean_cost"] <= s["max_cost"] and s["success_rate"] == 1.0
    table = run("naive", "--n", "3").stdout
    assert "office-s0-01" in table and "mean C" in table


def test_maps_written_give_the_same_numbers(tmp_path):
    run("maps", "--out", str(tmp_path), "--n", "3", "--seed", "4")
    assert len(list(tmp_path.glob("*.map"))) == 3 and len(list(tmp_path.glob("*.map.scen"))) == 3
    a = json.loads(run("naive", "--n", "3", "--seed", "4", "--json").stdout)
    b = json.loads(run("naive", str(tmp_path), "--json").stdout)
    assert a == b


needs_maps = pytest.mark.skipif(not SHARED_MAPS.is_dir(), reason="../shared/maps (the benchmark maps) is not present")


@needs_maps
def test_naive_on_real_maps_and_disk_vision():
    out = json.loads(run("naive", str(SHARED_MAPS / "movingai" / "maze-32-32-4.map"), str(SHARED_MAPS / "office"), "--json", "--vision", "disk", "--radius", "3").stdout)
    names = [d["name"] for d in out["domains"]]
    assert names[0] == "maze-32-32-4" and "willow_garage" in names
    assert out["summary"]["success_rate"] == 1.0


def test_render_writes_a_png(tmp_path):
    png = tmp_path / "fig2.png"
    run("render", "--n", "2", "--index", "1", "--out", str(png), "--shortest", "--triangles")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_eval_naive_matches_naive():
    a = json.loads(run("naive", "--n", "2", "--json").stdout)
    for fusion in ("vote", "max"):
        b = json.loads(run("eval", "naive", "--n", "2", "--json", "--fusion", fusion).stdout)
        assert [d.pop("deviations") for d in b["domains"]] == [0, 0]  # the naive pool is pi_0, step by step
        assert [d.pop("fallbacks") for d in b["domains"]] == [0, 0]  # and the loop guard never acts on it
        assert a == b


def test_train_then_eval_a_run(tmp_path):
    runs = tmp_path / "runs"
    args = ["train", "--config", "quick", "--runs", str(runs), "--name", "t",  # the built-in run file, by name
            "--set", "generations=1", "--set", "train_domains.n=2", "--set", "heldout_domains.n=1",
            "--set", "train_domains.height=40", "--set", "train_domains.width=40",
            "--set", "heldout_domains.height=40", "--set", "heldout_domains.width=40"]
    run(*args, cwd=tmp_path)  # from outside the clone
    assert (runs / "t" / "checkpoint.pt").exists()
    again = run(*args, ok=False)
    assert again.returncode == 2 and "already exists" in again.stderr and "Traceback" not in again.stderr
    out = json.loads(run("eval", str(runs / "t"), "--json").stdout)
    assert [p["name"] for p in out["pools"]] == ["supervised", "retrospective", "classical"]
    for p in out["pools"]:
        assert set(p["summary"]) == {"mean_cost", "std_cost", "min_cost", "max_cost", "success_rate"}
        assert len(p["domains"]) == 2
    held = json.loads(run("eval", str(runs / "t"), "--heldout", "--json").stdout)
    assert len(held["pools"][0]["domains"]) == 1
    figs = tmp_path / "figs"
    run("figures", str(runs / "t"), "--out", str(figs))
    for name in ("fig1_convergence", "fig2_domain_naive", "fig3_single_domain_cost", "fig4_mean_std"):
        assert (figs / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    file = tmp_path / "file"
    file.write_text("")
    for bad, needle in ((["figures", str(runs / "t"), "--out", str(file)], "not a folder"),
                        (["eval", str(runs / "t"), "--predicates", "ego"], "--predicates"),
                        (["train", "--config", "quick", "--runs", str(file), "--name", "z"], "--runs")):
        assert_one_line_error(run(*bad, ok=False), needle)


def test_tune_then_eval_the_pool(tmp_path):
    runs = tmp_path / "runs"
    args = ["tune", "--runs", str(runs), "--name", "g",  # without --config: the built-in tune.toml
            "--set", "tune.rounds=1", "--set", "tune.steps=5", "--set", "train_domains.n=2", "--set", "heldout_domains.n=1"]
    args += [x for t in ("train_domains", "heldout_domains") for k in ("height", "width") for x in ("--set", f"{t}.{k}=40")]
    out = run(*args, cwd=tmp_path).stdout
    assert "round  0  tuned C" in out and "round  1" in out
    figs = run("figures", str(runs / "g"), "--out", str(tmp_path / "figs"), ok=False)
    assert_one_line_error(figs, "tuning run")
    assert not (tmp_path / "figs").exists()  # refused before anything was created
    assert run(*args, ok=False).returncode == 2
    pool = runs / "g" / "pool.pt"
    from torchnav.world.maps import write_movingai
    from torchnav.world.office import office

    maps = tmp_path / "maps"
    maps.mkdir()
    for d in office(n=2, seed=0, height=40, width=40):
        write_movingai(d, maps / f"{d.name}.map")
    res = json.loads(run("eval", str(pool), str(maps), "--json").stdout)
    assert len(res["domains"]) == 2 and res["summary"]["success_rate"] == 1.0
    for bad in ("--best", "--predicates=ego"):
        assert_one_line_error(run("eval", str(pool), str(maps), bad, ok=False), bad.split("=")[0])
    bad = run("tune", "--config", "configs/tune.toml", "--set", "tune.tau=0", "--runs", str(runs), ok=False)
    assert bad.returncode == 2 and "tune.tau" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize(
    "args, needle",
    [
        (["naive", "--radius", "0"], "radius"),
        (["naive", "--radius", "-1"], "radius"),
        (["naive", "--cap-factor", "0"], "cap_factor"),
        (["naive", "--n", "1", "--cap-factor", "0.5"], "cap_factor"),
        (["naive", "--n", "1", "--device", "foo"], "'foo' is not a torch device"),
        (["maps", "--out", "maps-out", "--n", "0"], "--n"),
        (["train", "--config", "configs/quick.toml", "--name", "../escape"], "plain folder name"),
        (["train", "--config", "configs/quick.toml", "--name", ""], "run name is empty"),
        (["train", "--config", "configs/quick.toml", "--resume", "--overwrite"], "cannot be combined with --overwrite"),
        (["eval", "naive", "--n", "1", "--heldout"], "--heldout: needs a run folder"),
        (["naive", "--n", "0"], "--n"),
        (["naive", "--n", "1", "--unknown-cost", "0"], "unknown_cost"),
        (["naive", "does/not/exist.map"], "exist.map"),
        (["eval", "no-such-pool.pt"], "no such pool file"),
        (["train", "--config", "nope.toml"], "no such file"),
        (["train", "--config", "configs/quick.toml", "--set", "learn.capacity=2"], "learn.capacity"),
        (["train", "--set", "learn.capacity=2"], "configs/paper.toml: learn.capacity"),  # the default: paper
        (["tune", "--set", "tune.lr=0"], "configs/tune.toml: tune.lr"),
        (["train", "--config", "nosuch"], "built-in name: accuracy, paper-as-written, paper, quick, single-as-written, single, transfer, tune"),
        (["train", "--config", "configs"], "is a folder"),
        (["maps", "--out", "/dev/null/x"], "/dev/null is not a folder"),
        (["render", "--n", "1", "--out", "/dev/null/x.png"], "/dev/null is not a folder"),
        (["naive", "--n", "1", "--device", "meta"], "'meta' holds no data"),
        (["eval", "naive", "--n", "1", "--device", "meta"], "'meta' holds no data"),
        (["train", "--config", "quick", "--device", "meta"], "'meta' holds no data"),
        (["eval", "naive", "--n", "1", "--best"], "--best: needs a training run"),
        (["train", "--config", "quick", "--set", "generations=0"], "generations: is 0: torchnav train needs at least 1"),
        (["render", "--n", "1", "--out", "/nonexistent/dir/x.png"], "/nonexistent/dir does not exist"),
    ],
)
def test_bad_input_exits_2_with_a_message(args, needle, tmp_path):
    assert_one_line_error(run(*args, ok=False, cwd=REPO), needle)
    assert not os.path.exists("/nonexistent")  # refused, not made


def test_a_run_folder_is_locked_while_it_trains(tmp_path):
    """Two starts of the same run (the same --name twice, or a --resume of a run still training): the second
    is refused in one line naming the holder, before it reads or writes anything; once the first ends the
    folder is free again."""
    from torchnav.learn.runs import lock_run_dir

    runs = tmp_path / "runs"
    args = ["--runs", str(runs), "--name", "same", *_tiny("--set", "generations=1")]
    held = lock_run_dir(runs / "same", "train")  # as a first `torchnav train --name same` holds it
    try:
        for cmd in (["train", "--config", "quick"], ["tune", "--set", "tune.rounds=1", "--set", "tune.steps=2"]):
            p = run(*cmd, *args, ok=False)
            assert_one_line_error(p, f"another torchnav train is running in {runs / 'same'} (pid {os.getpid()}")
        assert not (runs / "same").exists()
    finally:
        held.close()
    run("train", "--config", "quick", *args)  # free again
    before = sorted(f.name for f in (runs / "same").iterdir())
    code = ("import sys, time\nfrom torchnav.learn.runs import lock_run_dir\nf = lock_run_dir(sys.argv[1], 'train')\n"
            "print('held', flush=True)\ntime.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code, str(runs / "same")], stdout=subprocess.PIPE, text=True, env=ENV)
    try:
        assert holder.stdout.readline().strip() == "held"
        p = run("train", "--config", "quick", *args, "--resume", "--set", "generations=2", ok=False)
        assert_one_line_error(p, f"another torchnav train is running in {runs / 'same'} (pid {holder.pid}")
    finally:
        holder.kill()
        holder.wait()
    assert sorted(f.name for f in (runs / "same").iterdir()) == before
    from torchnav.learn.runs import load_checkpoint

    assert load_checkpoint(runs / "same" / "checkpoint.pt")["generation"] == 1  # nothing trained alongside


def assert_one_line_error(p, needle):
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert needle in p.stderr and "Traceback" not in p.stderr


def test_bad_map_file_names_file_and_line(tmp_path):
    f = tmp_path / "bad.map"
    f.write_text("type octile\nheight 2\nwidth 3\nmap\n...\n..\n")
    p = run("naive", str(f), ok=False, subprocess_=True)  # the console entry point: exit status 2, no traceback
    assert p.returncode == 2 and "bad.map:6" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_cuda_is_one_line():
    p = run("naive", "--n", "1", "--device", "cuda", ok=False)
    assert p.returncode == 2 and "CUDA is not available" in p.stderr and "Traceback" not in p.stderr


def test_unreadable_pool_files_are_one_line(tmp_path):
    (tmp_path / "x.txt").write_text("hello\n")
    (tmp_path / "p.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(100))
    run("eval", "naive", "--n", "1")  # warm the kernels' cache
    good = tmp_path / "good.pt"
    from torchnav.policy.genes import naive_pool, save_pool
    from torchnav.policy.predicates import predicate_set

    save_pool(naive_pool(predicate_set("paper", 10, 10)), good)
    (tmp_path / "trunc.pt").write_bytes(good.read_bytes()[:300])
    for name in ("x.txt", "p.png", "trunc.pt"):
        p = run("eval", str(tmp_path / name), "--n", "1", ok=False)
        assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1 and name in p.stderr and "not a torchnav pool file" in p.stderr
    out = tmp_path / "file"
    out.write_text("")
    p = run("maps", "--out", str(out), "--n", "1", ok=False)
    assert p.returncode == 2 and "not a folder" in p.stderr and "Traceback" not in p.stderr


def test_options_after_positionals_and_scenarios_from_a_glob(tmp_path):
    run("maps", "--out", str(tmp_path / "m"), "--n", "2")
    maps = sorted((tmp_path / "m").iterdir())  # what a shell glob m/* hands over: .map and .map.scen
    assert len(maps) == 4
    out = json.loads(run("naive", str(maps[0]), "--json", *map(str, maps[1:])).stdout)
    assert [d["name"] for d in out["domains"]] == ["office-s0-00", "office-s0-01"]
    ev = json.loads(run("eval", "naive", *map(str, maps), "--json").stdout)
    assert ev["summary"] == out["summary"]


def test_subfolders_need_recursive(tmp_path):
    run("maps", "--out", str(tmp_path / "a" / "b"), "--n", "1")
    (tmp_path / "a" / "b" / "README.txt").write_text("These maps were written by torchnav maps.\n")
    p = run("naive", str(tmp_path / "a"), ok=False)
    assert p.returncode == 2 and "--recursive" in p.stderr
    out = json.loads(run("naive", str(tmp_path / "a"), "-r", "--json").stdout)
    assert [d["name"] for d in out["domains"]] == ["office-s0-00"]  # the README.txt is not a map


def test_render_says_the_path_it_wrote(tmp_path):
    p = run("render", "--n", "1", "--out", str(tmp_path / "noext"))
    assert p.stdout.strip() == f"wrote {tmp_path / 'noext.png'}"
    assert (tmp_path / "noext.png").exists() and not (tmp_path / "noext").exists()


def test_eval_of_runs_shows_naive_and_genes_prints_rules(tmp_path):
    runs = tmp_path / "runs"
    small = [x for t in ("train_domains", "heldout_domains") for k in ("height", "width") for x in ("--set", f"{t}.{k}=40")]
    small += ["--set", "train_domains.n=2", "--set", "heldout_domains.n=1"]
    run("train", "--config", "configs/quick.toml", "--runs", str(runs), "--name", "t", "--set", "generations=1", *small)
    run("tune", "--config", "configs/tune.toml", "--runs", str(runs), "--name", "g", "--set", "tune.rounds=1",
        "--set", "tune.steps=2", *small)
    again = run("tune", "--config", "configs/tune.toml", "--runs", str(runs), "--name", "g", *small, ok=False)
    assert again.returncode == 2 and "--overwrite" in again.stderr and "--resume" in again.stderr
    for name in ("t", "g"):
        out = json.loads(run("eval", str(runs / name), "--heldout", "--json").stdout)
        assert len(out["naive"]["domains"]) == 1 and len(out["pools"][0]["domains"]) == 1
        assert out["naive"]["domains"][0]["name"] == out["pools"][0]["domains"][0]["name"]
        table = run("eval", str(runs / name)).stdout
        assert "naive C" in table and "naive: mean C" in table
    p = run("eval", str(runs / "t"), "--n", "3", ok=False)
    assert p.returncode == 2 and "own world settings" in p.stderr
    genes = run("genes", str(runs / "t"), "--pool", "supervised", "--top", "2").stdout
    assert "supervised:" in genes and genes.count("IF ") == 2 and "THEN" in genes
    # a training run's genes with their ages, read from the checkpoint's learning statistics
    from torchnav.learn.runs import load_run

    t = load_run(runs / "t")
    ages = t.gene_stats.age[0]
    w = t.pool.weight[0].masked_fill(~t.pool.alive[0], float("-inf"))
    top = sorted(range(len(w)), key=lambda g: -float(w[g]))[:2]  # the heaviest two, as genes prints them
    rules = [line for line in genes.splitlines() if line.startswith("IF ")]
    assert [f"age {int(ages[g]):,}, " in r for g, r in zip(top, rules)] == [True, True], (rules, ages)
    tuned = run("genes", str(runs / "g")).stdout
    assert tuned.count("THEN") >= 3 and "age " not in tuned  # a tuning run keeps no learning statistics
    assert "age " not in run("genes", str(runs / "g" / "pool.pt")).stdout  # nor does a pool file
    bad = run("genes", str(runs / "t"), "--pool", "nope", ok=False)
    assert bad.returncode == 2 and "supervised" in bad.stderr


@pytest.mark.parametrize("columns", [80, 160])
def test_progress_fits_the_terminal_and_gives_an_eta(columns, tmp_path):
    """On a terminal ``torchnav train`` draws one tqdm bar, redrawn in place (no new line per
    generation), never wider than the terminal, with an ETA."""
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, columns, 0, 0))
    small = [x for t in ("train_domains", "heldout_domains") for k in ("height", "width") for x in ("--set", f"{t}.{k}=30")]
    cmd = [sys.executable, "-m", "torchnav", "train", "--config", "configs/quick.toml", "--runs", str(tmp_path),
           "--name", "p", "--set", "generations=3", "--set", "train_domains.n=2", "--set", "heldout_domains.n=1", *small]
    p = subprocess.Popen(cmd, cwd=REPO, env=dict(ENV, COLUMNS=str(columns)), stdin=slave, stdout=slave, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    assert p.wait(timeout=600) == 0
    os.close(master)
    text = b"".join(chunks).decode("utf-8", "replace")
    import re

    plain = re.sub(r"\x1b\[[0-9;]*[A-Za-z]", "", text)
    bar_lines = [seg for line in plain.split("\n") for seg in line.split("\r") if "train p" in seg]
    assert bar_lines, text
    assert max(len(s.rstrip()) for s in bar_lines) <= columns, max(bar_lines, key=len)
    assert any("3/3" in s for s in bar_lines) and any(re.search(r"<\d\d:\d\d", s) for s in bar_lines)
    assert "%%" not in plain
    lines_with_bar = [line for line in plain.split("\n") if "train p" in line]
    assert len(lines_with_bar) <= 2, "the bar is redrawn in place, not printed once per generation"


def test_run_files_that_are_binary_or_empty_are_refused(tmp_path):
    (tmp_path / "bin.toml").write_bytes(b"\x7fELF\x02\x01\x01\x00\xff\xfe" + bytes(50))
    (tmp_path / "empty.toml").write_text("# only a comment\n")
    assert_one_line_error(run("train", "--config", str(tmp_path / "bin.toml"), ok=False), "is not a text file")
    assert_one_line_error(run("tune", "--config", str(tmp_path / "empty.toml"), ok=False), "sets nothing")


def test_failures_never_look_like_a_cost():
    """At cap factor 1 no naive robot arrives: the metric's numbers stay (C = cap / |p*| = 1), but the
    table says 'failed' and the summary says that no robot arrived."""
    table = run("naive", "--n", "2", "--cap-factor", "1").stdout
    rows = [line for line in table.splitlines() if line.startswith("office-")]
    assert len(rows) == 2 and all("failed" in r and "1.000" not in r for r in rows)
    assert "success 0%" in table and "NO ROBOT ARRIVED" in table and "no path cost" in table
    out = json.loads(run("naive", "--n", "2", "--cap-factor", "1", "--json").stdout)
    assert out["summary"]["mean_cost"] == 1.0 and out["summary"]["success_rate"] == 0.0


def test_tables_align_wide_names(tmp_path):
    (tmp_path / "办公室.txt").write_text("S...#\n.##.#\n....G\n")
    (tmp_path / "b.txt").write_text("S....\n.##..\n....G\n")
    from torchnav.world.metrics import display_width as _width

    for args in (["naive", str(tmp_path)], ["eval", "naive", str(tmp_path)]):
        head, *rows = [x.rstrip() for x in run(*args).stdout.splitlines() if x.startswith(("domain", "b ", "办公室"))]
        assert len(rows) == 2 and {_width(r) for r in rows} == {_width(head) - 4}, rows  # 'success' vs 'yes' 


def test_genes_naive_and_version():
    out = run("genes", "naive").stdout
    assert out.count("IF 1.00 naive[") == 3 and "THEN left" in out
    from importlib.metadata import version

    p = run("--version")
    assert p.stdout.strip() == f"torchnav {version('torchnav')}"


def test_fusion_max_over_covering_genes_is_refused():
    """Under max the heaviest w * c wins; the seeds' weights grow with credit while a covering gene's
    stays near w_cover, so the pool would act as pi_0: refused, with the reason."""
    from dataclasses import replace

    import torch

    from torchnav.errors import ConfigError
    from torchnav.evaluation import check_fusion
    from torchnav.policy.genes import empty_keyed, naive_pool
    from torchnav.policy.predicates import predicate_set

    pool = naive_pool(predicate_set("paper", 10, 10))
    pool = replace(pool, weight=torch.tensor([[26.9, 2.5, 2.0]]))
    kg = empty_keyed(1, 4, [])
    kg = replace(kg, alive=torch.tensor([[True, False, False, False]]), weight=torch.tensor([[1.5, 0.0, 0.0, 0.0]]))
    keyed = replace(pool, keyed=kg)
    with pytest.raises(ConfigError, match="act exactly as pi_0.*26.90.*1.50"):
        check_fusion(keyed, "max")
    check_fusion(keyed, "vote")
    check_fusion(pool, "max")  # no covering genes: max is the paper's pi_1


def _tiny(*extra):
    small = [x for t in ("train_domains", "heldout_domains") for k in ("height", "width") for x in ("--set", f"{t}.{k}=30")]
    return [*small, "--set", "train_domains.n=1", "--set", "heldout_domains.n=1", *extra]


def test_interrupted_tune_resumes_to_the_same_result(tmp_path, monkeypatch):
    """Ctrl-C after round 0 keeps it (checkpointed before the progress callback); the message gives the
    command, and resuming gives the history and pools of an uninterrupted run."""
    import torch

    from torchnav.learn import gradient
    from torchnav.learn.runs import load_tune_checkpoint

    args = ["tune", "--runs", str(tmp_path), *_tiny("--set", "tune.rounds=1", "--set", "tune.steps=3")]
    run(*args, "--name", "a")
    save = gradient.Tuner.save_checkpoint

    def interrupt_after_round_0(self):
        save(self)
        raise KeyboardInterrupt

    monkeypatch.setattr(gradient.Tuner, "save_checkpoint", interrupt_after_round_0)
    p = run(*args, "--name", "b", "--overwrite", ok=False)
    assert p.returncode == 130 and "every finished round is in its checkpoint" in p.stderr
    cmd = p.stderr.split("continue with: ")[1].split()
    assert cmd[:2] == ["torchnav", "tune"] and cmd[-1] == "--resume" and "--overwrite" not in cmd
    monkeypatch.setattr(gradient.Tuner, "save_checkpoint", save)
    run(*cmd[1:])
    strip = lambda h: [{k: v for k, v in m.items() if k != "seconds"} for m in h]  # noqa: E731
    a, b = (json.loads((tmp_path / n / "history.json").read_text()) for n in "ab")
    assert strip(a) == strip(b) and [m["round"] for m in b] == [0, 1]
    ca, cb = (load_tune_checkpoint(tmp_path / n) for n in "ab")
    for key in ("pool", "best_pool"):
        assert all(torch.equal(ca[key][f], cb[key][f]) for f in ("alpha", "weight", "action", "alive", "active"))


def test_interrupted_train_says_how_to_resume(tmp_path, monkeypatch):
    """Ctrl-C before the first checkpoint: the same command again; after one: the command with --resume
    (and without --overwrite, which --resume refuses), and running that command finishes the run
    exactly as an uninterrupted one."""
    import shlex

    from torchnav.learn import train
    from torchnav.learn.runs import load_checkpoint

    real = train.Trainer.train_generation

    def interrupt_at_1(self):
        if self.generation == 1:
            raise KeyboardInterrupt
        return real(self)

    args = ["train", "--config", "quick", "--runs", str(tmp_path), *_tiny(), "--set", "generations=2"]
    with monkeypatch.context() as m:
        m.setattr(train.Trainer, "train_generation", lambda self: (_ for _ in ()).throw(KeyboardInterrupt()))
        p = run(*args, "--name", "first", ok=False)
    assert p.returncode == 130 and "nothing was finished yet" in p.stderr and "--resume" not in p.stderr
    assert p.stderr.split("continue with: ")[1].split()[:4] == ["torchnav", "train", "--config", "quick"]
    with monkeypatch.context() as m:
        m.setattr(train.Trainer, "train_generation", interrupt_at_1)
        p = run(*args, "--name", "later", "--overwrite", ok=False)
    assert "every finished generation is in its checkpoint" in p.stderr and p.stderr.rstrip().endswith("--name later --resume")
    assert "--overwrite" not in p.stderr
    again = shlex.split(p.stderr.split("continue with: ")[1].strip())
    assert again[0] == "torchnav"
    run(*again[1:])
    run(*args, "--name", "straight")
    strip = lambda h: [{k: v for k, v in g.items() if k not in ("robot_steps_per_s", "seconds")} for g in h]  # noqa: E731
    resumed, straight = (load_checkpoint(tmp_path / n / "checkpoint.pt") for n in ("later", "straight"))
    assert resumed["generation"] == 2 and strip(resumed["history"]) == strip(straight["history"])


def test_resume_needs_the_commands_own_checkpoint(tmp_path):
    """``--resume`` on a folder without the command's checkpoint (another command's run, an older
    torchnav's, or one that never finished a generation) is refused and the folder left as it was."""
    runs = tmp_path / "runs"
    (runs / "r").mkdir(parents=True)
    (runs / "r" / "pool.pt").write_bytes(b"a tune run of an older torchnav")
    for cmd, ckpt in (("train", "checkpoint.pt"), ("tune", "tune-checkpoint.pt")):
        p = run(cmd, "--config", "quick", "--runs", str(runs), "--name", "r", "--resume", ok=False)
        assert_one_line_error(p, f"has no {ckpt} to resume")
    assert sorted(x.name for x in (runs / "r").iterdir()) == ["pool.pt"]


def test_render_checks_the_file_it_writes(tmp_path):
    (tmp_path / "fig.png").mkdir()  # render --out fig writes fig.png, here a folder
    assert_one_line_error(run("render", "--n", "1", "--out", str(tmp_path / "fig"), ok=False), "--out")


def test_a_bad_tune_family_is_refused_before_anything_is_written(tmp_path):
    p = run("tune", "--runs", str(tmp_path), "--name", "t", "--set", 'tune.families=["heading"]', ok=False)
    assert_one_line_error(p, "tune.families")
    assert not (tmp_path / "t").exists()


def test_eval_of_an_older_checkpoint_names_the_version(tmp_path):
    import torch

    from torchnav.learn.runs import CKPT_FORMAT

    (tmp_path / "old").mkdir()
    torch.save({"format": CKPT_FORMAT, "version": 1}, tmp_path / "old" / "checkpoint.pt")
    assert_one_line_error(run("eval", str(tmp_path / "old"), ok=False), "older torchnav")


def test_transfer_run_trains_its_prior_and_eval_shows_the_learned_planner(tmp_path):
    """A tiny configs/transfer.toml run: the prior is trained first (said on the terminal, with its scores on
    held-out floors), `torchnav prior` scores it, eval shows the pools and the learned planner alone next to
    pi_0, naive --prior evaluates the planner on any maps in the run's own world, and a run without a prior
    is refused by --prior in one line."""
    small = ["generations=1", "frozen_every=1", "paths_every=0", "train_domains.n=2", "heldout_domains.n=2",
             "prior.domains.n=3", "prior.epochs=1", "prior.channels=4"]
    small += [f"{t}.{k}=40" for t in ("train_domains", "heldout_domains", "prior.domains") for k in ("height", "width")]
    args = ["train", "--config", "transfer", "--name", "tr"] + [x for o in small for x in ("--set", o)]
    r = run(*args, cwd=tmp_path)
    assert "training the occupancy prior on 3 floors" in r.stdout and "prior ready" in r.stdout
    assert "on 2 held-out floors: Brier" in r.stdout  # [prior] monitor: scored after each epoch, the last printed
    r = run("prior", "runs/tr", "--json", cwd=tmp_path)
    rep = json.loads(r.stdout)
    assert rep["floors"] == "the run's 2 held-out domains" and len(rep["maps"]) == 2
    assert 0 < rep["quality"]["cells"] and set(rep["quality"]) >= {"brier", "skill", "auc", "reliability", "by_distance"}
    r = run("prior", "runs/tr", "--n", "1", "--seed", "0", cwd=tmp_path)
    assert "overlap the prior's training floors" in r.stdout and "distance to known" in r.stdout
    r = run("eval", "runs/tr", "--heldout", cwd=tmp_path)
    assert "the learned planner pi_L alone" in r.stdout and "pool supervised" in r.stdout
    # the title names the run's own rules (transfer.toml: the absolute price, trust from the skill on its ramp)
    assert "(unknown cells cost 1 + 10 trust q, trust from the prior's skill so far (0.1 to 0.25))" in r.stdout
    r = run("eval", "runs/tr", "--heldout", "--json", cwd=tmp_path)
    pools = {p["name"]: p for p in json.loads(r.stdout)["pools"]}
    assert {"supervised", "retrospective", "learned planner"} <= set(pools)
    assert all(d["success"] for d in pools["learned planner"]["domains"])
    r = run("naive", "--prior", "runs/tr", "--n", "2", "--seed", "1", "--json", cwd=tmp_path)
    costs = [d["cost"] for d in json.loads(r.stdout)["domains"]]
    assert len(costs) == 2
    r = run("naive", "--prior", "runs/tr", "--unknown-cost", "2", cwd=tmp_path, ok=False)
    assert r.returncode == 2 and "--prior" in r.stderr
    # the run's own world (vision, radius, cap), not the command's defaults; another one is refused in one line
    r = run("naive", "--prior", "runs/tr", "--n", "1", "--radius", "3", cwd=tmp_path, ok=False)
    assert r.returncode == 2 and "plans in its own world" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = run("naive", "--prior", "runs/tr", "--n", "1", "--seed", "1", "--radius", "5", "--vision", "paper", cwd=tmp_path)
    assert "vision=paper, r=5" in r.stdout
    r = run("train", "--config", "quick", "--name", "plain", "--set", "generations=1", "--set", "train_domains.n=1",
            "--set", "heldout_domains.n=0", "--set", "train_domains.height=40", "--set", "train_domains.width=40",
            cwd=tmp_path)
    r = run("naive", "--prior", "runs/plain", "--n", "1", cwd=tmp_path, ok=False)
    assert r.returncode == 2 and "no learned prior" in r.stderr


def test_help_imports_neither_torch_nor_numba():
    """``torchnav --help`` and every command's ``--help`` start without torch (and numba): a fraction of
    a second instead of torch's import (benchmarks/startup.py times it)."""
    import subprocess
    import sys

    from torchnav.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    code = ("import sys\nfrom torchnav.cli import main\nfor argv in {argvs!r}:\n    try:\n        main(argv)\n"
            "    except SystemExit:\n        pass\nprint(sorted(m for m in ('torch', 'numba', 'numpy') if m in sys.modules))")
    argvs = [["--help"], ["--version"]] + [[c, "--help"] for c in sub.choices]
    out = subprocess.run([sys.executable, "-c", code.format(argvs=argvs)], capture_output=True, text=True, cwd=REPO,
                         check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_the_train_line_marks_a_pool_sent_back_to_its_best():
    from torchnav.cli import _costs_line

    pools = {"a": {"mean_cost": 1.5, "frozen": {"mean_cost": 1.7}, "best": {"generation": 3}, "reverted": True},
             "b": {"mean_cost": 1.25, "frozen": {"mean_cost": 1.2}, "best": {"generation": 5}, "reverted": False},
             "c": {"mean_cost": 2.0, "heldout": {"mean_cost": 1.9}},
             "d": {"mean_cost": 1.0, "frozen": {"mean_cost": 1.1}, "best": {"generation": -1}, "reverted": True}}
    assert _costs_line(pools) == "a 1.500 f1.700 <g3  b 1.250 f1.200  c 2.000 h1.900  d 1.000 f1.100 <start"


def test_sweep_drives_its_trials_in_a_locked_folder_and_writes_the_table(tmp_path, monkeypatch):
    """``torchnav sweep`` without Ray running anything (its run_sweep replaced): the plan is written first, the
    trials run while the folder is locked (a second driver is refused), the table is written as CSV and
    JSON and printed, and a trial that failed makes the exit status 1."""
    require_ray_tune()
    from torchnav.errors import ConfigError
    from torchnav.learn.runs import lock_run_dir
    from torchnav.sweep import runner

    seen = {}

    def fake_run_sweep(plan, sweep_dir, address=None, cpus=None, resume=False, echo=print):
        seen["plan"] = json.loads((sweep_dir / "sweep.json").read_text())
        try:
            lock_run_dir(sweep_dir, "sweep").close()
        except ConfigError as e:
            seen["locked"] = str(e)
        return [{"trial": t["name"], "setting": t["setting"], "replicate": t["replicate"], "status": "failed",
                 "attempts": 1, "wall_s": 1.0, "wall_s_last": 1.0, "generations": None, "error": "no Ray here",
                 "pools": {}} for t in plan["trials"]]

    monkeypatch.setattr(runner, "run_sweep", fake_run_sweep)
    p = run("sweep", "--config", "sweep-tiny", "--runs", str(tmp_path), "--cpus", "2", ok=False)
    assert p.returncode == 1, p.stderr
    sweep = tmp_path / "sweep-tiny"
    assert seen["plan"]["name"] == "sweep-tiny" and len(seen["plan"]["trials"]) == 4
    assert "another torchnav sweep is running" in seen["locked"]
    assert p.stdout.startswith("sweep sweep-tiny: 4 trials on a local Ray (2 CPUs)")
    assert "0 of 4 trials finished" in p.stdout and f"again with: torchnav sweep --report {sweep}" in p.stdout
    res = json.loads((sweep / "results.json").read_text())
    assert res["sweep"] == "sweep-tiny" and [t["error"] for t in res["trials"]] == ["no Ray here"] * 4
    assert (sweep / "results.csv").read_text().count("\n") >= 1
    lock_run_dir(sweep, "sweep").close()  # released
