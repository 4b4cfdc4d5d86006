"""Helpers shared by several test modules (imported by name: pytest puts tests/ on the path)."""

from __future__ import annotations

import http.server
import importlib.util
import math
import os
import socket
import sys
import threading
from pathlib import Path
from typing import Any

import pytest

from drake_hopleg.trial.metrics import DropMetrics

STUDIES = Path(__file__).resolve().parents[1] / "studies"

CHROMIUM = Path("/usr/bin/chromium")
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def browser_or_skip() -> Path:
    """The headless browser; skips without one, fails under CI=true (where .ci/run installs it)."""
    if CHROMIUM.is_file():
        return CHROMIUM
    if IN_CI:
        pytest.fail(f"CI=true but there is no browser at {CHROMIUM}")
    pytest.skip(f"no browser at {CHROMIUM}")


def synthetic_metrics(peak: float, impact: float = 0.203) -> DropMetrics:
    """The metrics of a clean landing with peak link torque `peak` [N m] and the paper's reward."""
    return DropMetrics(impact_time=impact, peak_grf=1100.0, peak_grf_100ms=1100.0,
                       peak_link_torque=peak, peak_link_torque_time_after_impact=0.02,
                       peak_motor_torque_reflected=300.0, peak_current=20.0,
                       min_knee_angle=1.5, max_knee_angle=1.9, voltage_saturation_fraction=0.0,
                       foot_slip=0.0, max_penetration=0.001, knee_at_limit=False,
                       other_contact=False, reward=math.exp(-1e-3 * peak), failed=False,
                       reason="")


def one_line(err: str, prefix: str) -> str:
    """The one line of `err` (Drake's own warnings aside), which starts with `prefix`; no
    traceback."""
    lines = [line for line in err.strip().splitlines()
             if line.strip() and not line.startswith("WARNING:drake:")]  # Drake's own notes
    assert len(lines) == 1, err
    assert lines[0].startswith(prefix) and "Traceback" not in err
    return lines[0]


def listener(reply: bytes | None) -> int:
    """A TCP listener on 127.0.0.1 that never answers (reply None) or sends `reply`."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held = []

    def serve() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            held.append(conn)
            if reply is not None:
                conn.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    return server.getsockname()[1]


def http_server() -> int:
    """An HTTP server on 127.0.0.1 (answers 501/400 to anything else); returns its port."""
    class Quiet(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args: Any) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server.server_address[1]


def strict_files(folder: Path) -> list[Path]:
    """Every *.json under `folder`, each checked to be strict JSON (`results.read_json`)."""
    from drake_hopleg.results import read_json

    files = sorted(folder.rglob("*.json"))
    for path in files:
        read_json(path)  # refuses a bare NaN, Infinity or -Infinity
    return files


def load_study(name: str):
    """The study script studies/NAME.py as a module (registered in sys.modules, so that its
    dataclasses and pickling work), without installing it."""
    spec = importlib.util.spec_from_file_location(f"study_{name}", STUDIES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
