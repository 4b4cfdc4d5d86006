"""Runs that must neither hang, nor collide, nor leave orphans: bounded waits on a Dask
scheduler, one run per output folder, workers that die with their parent, Ctrl+C as one line,
stale temporaries cleaned up, bad folders and flags refused before any work."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
from filelock import FileLock
from hopleg_test_support import http_server as _http_server
from hopleg_test_support import listener as _listener
from hopleg_test_support import one_line as _one_line

from drake_hopleg.cli.learn import main as learn_main
from drake_hopleg.cli.sweep import main as sweep_main
from drake_hopleg.cli.sweep import sweep_executor
from drake_hopleg.learning import C1, RLPF, ProblemObjective, load_checkpoint, run_learning
from drake_hopleg.learning.parallel import ClusterError, make_executor
from drake_hopleg.results import LOCK_NAME, atomic_write_text, remove_stale_temporaries

SPACE = C1.space()
LEARN = ["--case", "rigid", "--quiet", "--trials", "4", "--batch", "2"]


# --- a --scheduler that is not a Dask scheduler -------------------------------------------------


@pytest.mark.parametrize("peer", ["silent", "garbage", "http"])
def test_a_scheduler_address_that_is_not_dask_fails_within_the_timeout(peer):
    port = {"silent": lambda: _listener(None), "garbage": lambda: _listener(b"\xff" * 64),
            "http": _http_server}[peer]()
    start = time.monotonic()
    with pytest.raises(ConnectionError, match="not a Dask scheduler"):
        make_executor(scheduler=f"tcp://127.0.0.1:{port}", connect_timeout_s=1.0)
    assert time.monotonic() - start < 5.0


def test_learn_with_a_silent_scheduler_exits_2_with_one_line(tmp_path, capsys):
    port = _listener(None)
    start = time.monotonic()
    assert learn_main([*LEARN, "--scheduler", f"tcp://127.0.0.1:{port}",
                       "--out", str(tmp_path / "out")]) == 2
    assert time.monotonic() - start < 20.0
    _one_line(capsys.readouterr().err, "hopleg learn: error: could not connect")


# --- a cluster that loses its workers -----------------------------------------------------------


def test_losing_every_worker_ends_the_run_with_an_intact_checkpoint(tmp_path):
    import distributed

    checkpoint = tmp_path / "checkpoint.json"
    objective = ProblemObjective("C1")

    def run(**kwargs):
        return run_learning(objective, SPACE, RLPF(1, budget=16, seed=3, n_init=4), batch=4,
                            checkpoint_path=checkpoint, progress=False, **kwargs)

    uninterrupted = run_learning(objective, SPACE, RLPF(1, budget=16, seed=3, n_init=4),
                                 trials=16, batch=4, progress=False)
    with distributed.LocalCluster(n_workers=0, processes=True, dashboard_address=":0",
                                  scheduler_port=0) as cluster:
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", cluster.scheduler_address,
             "--no-nanny", "--nthreads", "1", "--no-dashboard"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            executor = make_executor(scheduler=cluster.scheduler_address, connect_timeout_s=5.0,
                                     no_worker_timeout_s=1.5)
            deadline = time.monotonic() + 30.0
            while executor._workers() == 0 and time.monotonic() < deadline:
                time.sleep(0.2)
            run(trials=8, executor=executor)  # two rounds on the worker
            worker.kill()
            worker.wait(10)
            before = checkpoint.read_bytes()
            start = time.monotonic()
            with pytest.raises(ClusterError, match="no workers"):
                run(trials=16, executor=executor, resume=True)
            assert time.monotonic() - start < 15.0
            executor.shutdown()
        finally:
            worker.kill()
            worker.wait(10)
    assert checkpoint.read_bytes() == before
    assert run(trials=16, resume=True).records == uninterrupted.records


# --- a trial that never returns ----------------------------------------------------------------


class HangingObjective:
    """C1 that never returns for x above `threshold` (a stuck simulator)."""

    def __init__(self, threshold: float) -> None:
        self.threshold = threshold

    def __repr__(self) -> str:
        return f"HangingObjective({self.threshold})"

    def __call__(self, params: Mapping[str, float]) -> dict[str, Any]:
        if params["x"] > self.threshold:
            time.sleep(3600)
        return {"reward": float(C1(params["x"])), "failed": False}


def test_a_trial_that_never_returns_is_timed_out_and_its_worker_killed():
    pool = make_executor(2)
    try:
        start = time.monotonic()
        result = run_learning(HangingObjective(0.8), SPACE, RLPF(1, budget=8, seed=3, n_init=8),
                              trials=8, batch=4, executor=pool, progress=False,
                              trial_timeout_s=0.5, max_retries=1)
        assert time.monotonic() - start < 30.0
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
    hung = [r for r in result.records if r["params"]["x"] > 0.8]
    assert hung, "the seed must propose a hanging trial"
    for record in hung:
        assert record["failed"] and "TimeoutError: no result after 0.5 s" in record["reason"]
        assert record["attempts"] == 2
    for record in result.records:
        if record["params"]["x"] <= 0.8:
            assert not record["failed"] and record["reward"] == float(C1(record["params"]["x"]))


# --- one run per output folder, stale temporaries -----------------------------------------------


def test_a_second_run_into_a_locked_folder_fails_at_once(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    with FileLock(out / LOCK_NAME, timeout=0):  # another run holds the folder
        start = time.monotonic()
        assert learn_main([*LEARN, "--workers", "1", "--out", str(out)]) == 2
        _one_line(capsys.readouterr().err, "hopleg learn: error: --out")
        assert sweep_main(["--quick", "--workers", "1", "--no-progress", "--out",
                           str(out)]) == 2
        assert "another run is using this folder" in _one_line(capsys.readouterr().err,
                                                               "hopleg sweep: error: --out")
        assert time.monotonic() - start < 20.0
    assert not (out / "checkpoint.json").exists() and not (out / "points").exists()


def test_stale_temporaries_are_removed_on_the_next_start(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    stale = out / ".checkpoint.json.k2j4_x9a.tmp"  # left by a write stalled in fsync
    stale.write_text("{")
    mine = out / "notes.tmp"  # not one of ours
    mine.write_text("keep")
    assert learn_main([*LEARN, "--workers", "1", "--out", str(out)]) == 0
    assert not stale.exists() and mine.read_text() == "keep"
    assert len(load_checkpoint(out / "checkpoint.json")["records"]) == 4
    assert not list(out.glob(".*.tmp"))
    atomic_write_text(out / "x.txt", "x")
    assert remove_stale_temporaries(out) == []


# --- bad folders and flags: one line, before any work ---------------------------------------------


def _points_file(out: Path) -> Path:
    out.mkdir()
    (out / "points").write_text("x")
    return out


def _blocker(tmp_path: Path) -> Path:
    path = tmp_path / "a_file"
    path.write_text("keep me")
    return path


@pytest.mark.parametrize(("make_out", "match"), [
    (lambda tmp: _blocker(tmp), "exists and is not a folder"),
    (lambda tmp: _blocker(tmp) / "sub", "not a writable folder"),
    (lambda tmp: (tmp / "out" / "checkpoint.json").mkdir(parents=True) or tmp / "out",
     "checkpoint.json is a folder"),
])
def test_learn_refuses_a_bad_out_before_any_work(tmp_path, capsys, make_out, match):
    out = make_out(tmp_path)
    assert learn_main([*LEARN, "--workers", "1", "--out", str(out)]) == 2
    assert match in _one_line(capsys.readouterr().err, "hopleg learn: error: --out")
    if out.is_dir():
        assert [p.name for p in out.iterdir()] == ["checkpoint.json"]


@pytest.mark.parametrize(("make_out", "match"), [
    (lambda tmp: _blocker(tmp), "exists and is not a folder"),
    (lambda tmp: _blocker(tmp) / "sub", "not a writable folder"),
    (lambda tmp: (tmp / "out" / "envelope.csv").mkdir(parents=True) or tmp / "out",
     "envelope.csv is a folder"),
    (lambda tmp: _points_file(tmp / "out"), "points is a file"),
])
def test_sweep_refuses_a_bad_out_before_any_work(tmp_path, capsys, make_out, match):
    out = make_out(tmp_path)
    assert sweep_main(["--quick", "--workers", "1", "--no-progress", "--out", str(out)]) == 2
    assert match in _one_line(capsys.readouterr().err, "hopleg sweep: error: --out")


def test_resume_without_a_checkpoint_says_how_to_start(tmp_path, capsys):
    assert learn_main([*LEARN, "--resume", "--out", str(tmp_path / "new")]) == 2
    line = _one_line(capsys.readouterr().err, "hopleg learn: error: --resume")
    assert "start the run without --resume" in line


@pytest.mark.parametrize("argv, flag", [
    (["--workers", "0"], "--workers must be an integer >= 1"),
    (["--workers", "-3"], "--workers must be an integer >= 1"),
    (["--trial-timeout", "0"], "--trial-timeout"),
    (["--no-worker-timeout", "nan"], "--no-worker-timeout"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers cannot be combined"),
])
def test_learn_bad_parallel_flags(tmp_path, capsys, argv, flag):
    assert learn_main([*LEARN, *argv, "--out", str(tmp_path / "out")]) == 2
    assert flag in _one_line(capsys.readouterr().err, "hopleg learn: error:")


@pytest.mark.parametrize("argv, flag", [
    (["--workers", "0"], "--workers must be an integer >= 1"),
    (["--point-timeout", "-1"], "--point-timeout"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers cannot be combined"),
])
def test_sweep_bad_parallel_flags(tmp_path, capsys, argv, flag):
    assert sweep_main(["--quick", "--no-progress", *argv, "--out", str(tmp_path / "o")]) == 2
    assert flag in _one_line(capsys.readouterr().err, "hopleg sweep:")
    assert not (tmp_path / "o").exists()


def test_learn_accepts_scheduler_local_with_workers(tmp_path, monkeypatch):
    import drake_hopleg.landing.objective as objective_module

    calls = []

    def fake_executor(objective, workers=None, scheduler=None, **kwargs):
        calls.append((workers, scheduler))
        return None  # evaluate in-process

    monkeypatch.setattr(objective_module, "make_rollout_executor", fake_executor)
    assert learn_main([*LEARN, "--scheduler", "local", "--workers", "2",
                       "--out", str(tmp_path)]) == 0
    assert calls == [(2, "local")]


def test_sweep_caps_workers_at_the_grid_points():
    args = SimpleNamespace(workers=1000, scheduler=None, point_timeout=10.0,
                           no_worker_timeout=10.0)
    pool = sweep_executor(args, points=4)
    try:
        assert pool._max_workers == 4
    finally:
        pool.shutdown()
    assert sweep_executor(args, points=1) is None  # one point: in-process


# --- kills: no orphans, Ctrl+C as one line --------------------------------------------------------


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        with open(task / "children") as handle:
            out += [int(x) for x in handle.read().split()]
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state not in ("Z", "X")


def _start(command: str, out: Path) -> subprocess.Popen:
    argv = {"learn": ["learn", *LEARN[:3], "--trials", "400", "--batch", "2", "--workers", "2"],
            "sweep": ["sweep", "--quick", "--workers", "2", "--no-progress"]}[command]
    return subprocess.Popen([sys.executable, "-m", "drake_hopleg.cli", *argv, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_for(condition, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.1)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("command", ["learn", "sweep"])
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_die_with_their_parent(tmp_path, command, sig):
    process = _start(command, tmp_path / "out")
    try:
        _wait_for(lambda: len([c for c in _children(process.pid) if _alive(c)]) >= 2)
        workers = _children(process.pid)
        os.kill(process.pid, sig)  # the parent only, as `kill PID` does
        process.wait(10)
        _wait_for(lambda: not any(_alive(pid) for pid in workers), timeout=10.0)
    finally:
        process.kill()
        process.communicate()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_exits_130_with_one_line_and_the_run_resumes(tmp_path):
    out = tmp_path / "out"
    process = _start("learn", out)
    _wait_for(lambda: (out / "checkpoint.json").exists())
    os.killpg(process.pid, signal.SIGINT)  # a terminal sends Ctrl+C to the whole group
    _, err = process.communicate(timeout=30)
    assert process.returncode == 130
    line = _one_line(err, "hopleg learn: interrupted;")
    assert "rerun with --resume" in line
    done = len(json.loads((out / "checkpoint.json").read_text())["records"])
    assert done > 0 and f"{done} trials are saved" in line
    load_checkpoint(out / "checkpoint.json")  # intact
    with pytest.raises(ProcessLookupError):  # no worker of the run is left
        os.killpg(process.pid, 0)
    assert learn_main([*LEARN[:3], "--batch", "2", "--workers", "1", "--trials", str(done + 2),
                       "--resume", "--out", str(out)]) == 0
    assert len(load_checkpoint(out / "checkpoint.json")["records"]) == done + 2


def test_finished_batches_yields_what_finishes_and_names_what_stalled():
    from concurrent.futures import ThreadPoolExecutor

    from drake_hopleg.learning.parallel import StalledError, finished_batches

    release = threading.Event()
    with ThreadPoolExecutor(2) as pool:
        quick = pool.submit(lambda: 1)
        stuck = pool.submit(release.wait)
        seen = []
        with pytest.raises(StalledError) as stall:
            for done in finished_batches(pool, [quick, stuck], timeout_s=0.3):
                seen.extend(done)
        release.set()
    assert seen == [quick] and stall.value.pending == {stuck}
    assert "no task finished for 0.3 s (1 unfinished)" in str(stall.value)
