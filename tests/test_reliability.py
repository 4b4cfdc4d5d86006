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
