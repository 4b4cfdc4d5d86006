"""The newer commands are as solid as `learn` and `sweep`: `hopleg robust` checks its scheduler
and --out (and locks it) before any work and ends on Ctrl+C with one line; a learning checkpoint
whose reward or counter was forged is refused even when re-hashed; a learn resumes with the same
configuration under another file name."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from filelock import FileLock
from hopleg_test_support import http_server, listener, one_line

from drake_hopleg.cli.learn import main as learn_main
from drake_hopleg.cli.robust import main as robust_main
from drake_hopleg.learning.checkpoint import checkpoint_digest
from drake_hopleg.results import LOCK_NAME

# --- hopleg robust: scheduler, --out, lock, Ctrl+C ---------------------------------------------


def _scheduler(kind: str) -> list[str]:
    if kind == "silent":
        return ["--scheduler", f"tcp://127.0.0.1:{listener(None)}"]
    if kind == "http 400":
        return ["--scheduler", f"tcp://127.0.0.1:{http_server()}"]
    if kind == "http scheme":
        return ["--scheduler", f"http://127.0.0.1:{http_server()}"]
    if kind == "empty":
        return ["--scheduler", ""]
    return ["--scheduler", "tcp://127.0.0.1:1", "--workers", "2"]


@pytest.mark.parametrize(("kind", "match"), [
    ("silent", "not a Dask scheduler"), ("http 400", "not a Dask scheduler"),
    ("http scheme", "not a Dask scheduler"), ("empty", "--scheduler must be 'local' or an "
                                                         "address"),
    ("workers", "--workers cannot be combined with --scheduler")])
def test_robust_refuses_a_bad_scheduler_before_any_work(tmp_path, capsys, kind, match):
    out = tmp_path / "out"
    start = time.monotonic()
    assert robust_main(["--quick", "--no-progress", "--out", str(out), *_scheduler(kind)]) == 2
    assert time.monotonic() - start < 20.0  # the handshake's 10 s bound, loaded machine
    assert match in one_line(capsys.readouterr().err, "hopleg robust: error:")
    assert not out.exists()  # nothing created before the refusal


@pytest.mark.parametrize(("make_out", "match"), [
    (lambda tmp: (tmp / "file").write_text("x") and tmp / "file", "exists and is not a folder"),
    (lambda tmp: Path("/proc/x"), "not a writable folder"),
    (lambda tmp: (tmp / "o" / "summary.md").mkdir(parents=True) or tmp / "o",
     "summary.md is a folder")])
def test_robust_refuses_a_bad_out_before_any_work(tmp_path, capsys, make_out, match):
    out = make_out(tmp_path)
    assert robust_main(["--quick", "--no-progress", "--workers", "1", "--out", str(out)]) == 2
    assert match in one_line(capsys.readouterr().err, "hopleg robust: error: --out")
    assert not (out / "learning").exists() if out.is_dir() else True


def test_robust_refuses_a_locked_folder_at_once(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    with FileLock(out / LOCK_NAME, timeout=0):
        assert robust_main(["--quick", "--no-progress", "--workers", "1", "--out",
                            str(out)]) == 2
    assert "another run is using this folder" in one_line(capsys.readouterr().err,
                                                          "hopleg robust: error: --out")
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups")
def test_robust_ctrl_c_is_one_line_and_exit_130(tmp_path):
    out = tmp_path / "out"
    process = subprocess.Popen(
        [sys.executable, "-m", "drake_hopleg.cli", "robust", "--quick", "--skip-sensitivity",
         "--workers", "2", "--no-progress", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "learning").exists():  # the run is under way
            assert process.poll() is None and time.monotonic() < deadline
            time.sleep(0.1)
        time.sleep(2.0)
        os.killpg(process.pid, signal.SIGINT)  # a terminal sends Ctrl+C to the whole group
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 130, err
    line = one_line(err, "hopleg robust: interrupted;")
    assert "rerun the same command to continue" in line
    with pytest.raises(ProcessLookupError):  # no worker of the run is left
        os.killpg(process.pid, 0)


# --- learning checkpoints: forged rewards and counters; resume by content ----------------------

LEARN = ["--case", "rigid", "--quiet", "--batch", "2", "--workers", "1", "--recheck", "0"]


@pytest.fixture(scope="module")
def learned(tmp_path_factory) -> Path:
    """A 4-trial learn (fast fidelity, in-process) with its config given as a file."""
    folder = tmp_path_factory.mktemp("learn")
    (folder / "a.yaml").write_text("transmission: {stiffness: 930.0}\n")
    assert learn_main([*LEARN, "--trials", "4", "--config", str(folder / "a.yaml"), "--out",
                       str(folder / "run")]) == 0
    return folder


def _forged(learned: Path, tmp_path: Path, edit) -> Path:
    out = tmp_path / "run"
    out.mkdir()
    data = json.loads((learned / "run" / "checkpoint.json").read_text())
    edit(data)
    data["sha256"] = checkpoint_digest(data)  # re-hashed: the hash alone cannot catch it
    (out / "checkpoint.json").write_text(json.dumps(data))
    return out


def _reward(data: dict, value: float) -> None:
    index = next(i for i, r in enumerate(data["records"]) if not r["failed"])
    data["records"][index]["reward"] = value
    data["optimizer_state"]["particles"]["rewards"][index] = value


@pytest.mark.parametrize(("edit", "match"), [
    (lambda d: _reward(d, 0.999), r"record \d\.reward: 0\.999 is not the reward of its "
                                  "recorded landing"),
    (lambda d: d["optimizer_state"].update(n_asked=-3), "optimizer_state.n_asked: must be 4"),
    (lambda d: d["optimizer_state"].update(n_asked=7), "optimizer_state.n_asked: must be 4"),
])
def test_a_forged_checkpoint_is_refused_even_when_rehashed(learned, tmp_path, capsys, edit,
                                                           match):
    out = _forged(learned, tmp_path, edit)
    before = (out / "checkpoint.json").read_bytes()
    assert learn_main([*LEARN, "--trials", "6", "--config", str(learned / "a.yaml"), "--resume",
                       "--out", str(out)]) == 2
    line = one_line(capsys.readouterr().err, "hopleg learn: error:")
    assert re.search(match, line), line
    assert (out / "checkpoint.json").read_bytes() == before  # untouched


def test_resume_with_the_same_config_under_another_name(learned, tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "checkpoint.json").write_bytes((learned / "run" / "checkpoint.json").read_bytes())
    (tmp_path / "b.yaml").write_bytes((learned / "a.yaml").read_bytes())
    assert learn_main([*LEARN, "--trials", "6", "--config", str(tmp_path / "b.yaml"),
                       "--resume", "--out", str(out)]) == 0, capsys.readouterr().err
    assert len(json.loads((out / "checkpoint.json").read_text())["records"]) == 6
    # ... but another content under the same name is still refused.
    (tmp_path / "b.yaml").write_text("transmission: {stiffness: 931.0}\n")
    assert learn_main([*LEARN, "--trials", "8", "--config", str(tmp_path / "b.yaml"),
                       "--resume", "--out", str(out)]) == 2
    assert "does not match this run" in one_line(capsys.readouterr().err, "hopleg learn: error:")


# --- hopleg explore: localhost by default, a busy --port, --save checked at start ---------------


def _listening_addresses(port: int) -> set[str]:
    """The local addresses (hex, as /proc/net/tcp* writes them) listening on `port`."""
    found = set()
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(name).read_text().splitlines()[1:]:
            fields = line.split()
            address, hex_port = fields[1].split(":")
            if int(hex_port, 16) == port and fields[3] == "0A":  # 0A = LISTEN
                found.add(address)
    return found


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads /proc/net/tcp")
def test_explorer_meshcat_listens_on_localhost_unless_told():
    from drake_hopleg.viz.explorer import start_meshcat

    meshcat, where = start_meshcat(port=0)
    assert _listening_addresses(meshcat.port()) == {"0100007F"}  # 127.0.0.1 only
    assert "localhost only" in where and "--host 0.0.0.0" in where
    exposed, where = start_meshcat(host="0.0.0.0", port=0)
    assert _listening_addresses(exposed.port()) - {"0100007F"}  # another interface too
    assert "every interface" in where


def test_explore_with_a_busy_port_is_one_line(capsys):
    import socket

    from drake_hopleg.cli.explore import main as explore_main

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        assert explore_main(["--port", str(port), "--duration", "0"]) == 2
    line = one_line(capsys.readouterr().err, "hopleg explore: --port")
    assert f"port {port} is in use" in line and "--port 0" in line


def test_explore_checks_the_save_path_at_start(capsys):
    from drake_hopleg.cli.explore import main as explore_main

    start = time.monotonic()
    with pytest.raises(SystemExit) as exit_info:
        explore_main(["--save", "/proc/x/a.yaml", "--duration", "0"])
    assert exit_info.value.code == 2 and time.monotonic() - start < 10.0  # before serving
    assert "--save /proc/x: not a writable folder" in capsys.readouterr().err


# --- a sweep point file: its summary fields against its own trace and bracket -------------------


@pytest.fixture(scope="module")
def sweep_point(tmp_path_factory) -> Path:
    """A real point file of the quick sweep (one point, no reflex, ~5 s)."""
    from drake_hopleg.cli.sweep import main as sweep_main

    out = tmp_path_factory.mktemp("sweep")
    assert sweep_main(["--quick", "--kh", "930", "--kp-kd", "1000:10", "--strategies", "none",
                       "--workers", "1", "--no-progress", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize(("edit", "match"), [
    # a height inside the bracket, never simulated
    (lambda r: r.update(safe_height=(r["safe_height"] + r["unsafe_height"]) / 2),
     r"result\.safe_height: \S+ m was never judged safe by the file's own trace"),
    (lambda r: r.update(unsafe_height=r["safe_height"]),
     r"result\.unsafe_height: \S+ m was never judged unsafe"),
    (lambda r: r["bracket_verdicts"]["safe"].update(height=r["unsafe_height"]),
     r"result\.safe_height: \S+ m differs from the file's own bracket_verdicts\.safe\.height"),
])
def test_a_point_file_whose_summary_disagrees_with_its_evidence_is_refused(
        sweep_point, tmp_path, capsys, edit, match):
    import shutil

    from drake_hopleg.cli.sweep import main as sweep_main
    from drake_hopleg.envelope.sweep import point_digest

    out = tmp_path / "sweep"
    shutil.copytree(sweep_point, out)
    (file,) = (out / "points").glob("*.json")
    record = json.loads(file.read_text())
    assert 0.0 < record["result"]["safe_height"] < record["result"]["unsafe_height"]
    edit(record["result"])
    record["sha256"] = point_digest(record)  # re-hashed: the hash alone cannot catch it
    file.write_text(json.dumps(record))
    assert sweep_main(["--quick", "--kh", "930", "--kp-kd", "1000:10", "--strategies", "none",
                       "--workers", "1", "--no-progress", "--out", str(out)]) == 2
    line = one_line(capsys.readouterr().err, "hopleg sweep: error:")
    assert re.search(match, line), line


def test_an_untouched_point_file_is_loaded(sweep_point, capsys):
    from drake_hopleg.cli.sweep import main as sweep_main

    assert sweep_main(["--quick", "--kh", "930", "--kp-kd", "1000:10", "--strategies", "none",
                       "--workers", "1", "--no-progress", "--out", str(sweep_point)]) == 0
    assert "0 points computed, 1 loaded" in capsys.readouterr().out


# --- bench, reproduce --publish, drop --reflex with a negative first value ----------------------


@pytest.mark.parametrize("step", ["0", "nan", "1", "-1e-4", "3e-4"])
def test_bench_refuses_a_bad_reference_step_in_one_line(capsys, step):
    from drake_hopleg.cli.bench import main as bench_main

    assert bench_main(["--reference-step", step]) == 2
    line = one_line(capsys.readouterr().err, "hopleg bench: error: --reference-step")
    assert "(0, 0.001] s" in line or "must divide controller.period" in line


def test_publish_is_refused_up_front_unless_the_run_makes_what_it_publishes(tmp_path, capsys):
    from drake_hopleg.cli.reproduce import main as reproduce_main

    out = tmp_path / "report"
    with pytest.raises(SystemExit) as exit_info:
        reproduce_main(["--publish", "--stages", "diagram", "--out", str(out)])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "--publish: the README's results need every default stage" in err
    assert "envelope" in err and not out.exists()  # refused before anything ran


def test_drop_reads_a_reflex_whose_first_value_is_negative(capsys):
    from drake_hopleg.cli.drop import main as drop_main

    assert drop_main(["--reflex", "-0.1,0.2,0.3", "--no-plot"]) == 2
    # read as the reflex (not "expected one argument"), then refused for its range
    assert "reflex.t1 = -0.1 is out of range" in capsys.readouterr().err


def test_the_config_bounds_from_the_command_line(tmp_path, capsys):
    from drake_hopleg.cli.drop import main as drop_main

    laughs = tmp_path / "laughs.yaml"
    laughs.write_text("a: &a [" + ",".join(["lol"] * 10) + "]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [" + ",".join([f"*{chr(97 + i)}"] * 10) + "]\n"
        for i in range(8)))
    deep = tmp_path / "deep.yaml"
    deep.write_text("[" * 100_000)
    for path, bound in ((laughs, "MAX_NODES"), (deep, "MAX_DEPTH")):
        for flag in ("--config", "--reflex-file"):
            start = time.monotonic()
            assert drop_main([flag, str(path), "--no-plot", "--out", str(tmp_path / "d")]) == 2
            assert time.monotonic() - start < 2.0
            assert bound in one_line(capsys.readouterr().err, "hopleg drop:")
    assert not (tmp_path / "d").exists()


# --- after a resume, the summaries say what was computed before and now -------------------------


@pytest.mark.parametrize(("trials", "computed", "rate", "text"), [
    (20, 0, None, "all 20 loaded from an earlier run (none computed in this run)"),
    (20, 0, float("nan"), "all 20 loaded from an earlier run (none computed in this run)"),
    (20, 8, 2.5, "8 computed in this run (2.50 trials/s), 12 loaded from an earlier run"),
    (20, 20, 4.0, "20 computed in this run (4.00 trials/s)"),
])
def test_the_sensitivity_summary_after_a_resume(trials, computed, rate, text):
    from drake_hopleg.robust.sensitivity_report import _computed_text

    assert _computed_text(trials, computed, rate) == text
