"""Meshcat playback: the saved HTML is self-contained, animated, and a real browser draws the leg.

The browser test opens the file in headless Chromium with the network off.  Without a browser it
skips locally and FAILS under CI (env CI=true), so a CI image without Chromium cannot pass
silently.
"""

from __future__ import annotations

import base64
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hopleg_test_support import browser_or_skip

from drake_hopleg.cli.view import main
from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.scenario import ConfigError, load_scenario
from drake_hopleg.viz.playback import OVERLAY_PATH, record_drop_html


def _short_config():
    config = load_scenario("compliant")
    config.drop.drop_height = 0.1
    config.drop.horizon = 0.3
    return config


@pytest.fixture(scope="module")
def playback_html(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("playback") / "drop.html"
    record_drop_html(_short_config(), path=path, label="test drop", frames_per_second=100.0)
    return path


def _commands(page: str) -> list[dict]:
    """The msgpack commands embedded in a StaticHtml page."""
    msgpack = pytest.importorskip("msgpack")
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", page)
    return [msgpack.unpackb(base64.b64decode(blob), raw=False, strict_map_key=False)
            for blob in blobs]


def test_html_is_self_contained_and_animated(playback_html: Path):
    page = playback_html.read_text(encoding="utf-8")
    assert playback_html.stat().st_size > 500_000  # three.js is inlined
    assert not re.search(r"<script[^>]+src=", page), "the page must not load scripts"
    assert "hopleg-caption" in page and "peak |link torque|" in page
    animations = [c for c in _commands(page) if c.get("type") == "set_animation"]
    assert len(animations) == 1
    tracks = {a["path"]: {t["name"]: len(t["keys"]) for t in a["clip"]["tracks"]}
              for a in animations[0]["animations"]}
    shank = [p for p in tracks if p.endswith("/illustration/hopleg/shank")]
    assert shank, f"no animated shank among {sorted(tracks)}"
    # 0.3 s at 100 frames per second: 31 keyframes of the leg, of the chart cursor too.
    assert tracks[shank[0]][".position"] > 10
    assert tracks[f"{OVERLAY_PATH}/cursor"][".position"] > 10
    assert any("/contact_forces/" in p for p in tracks), "the contact force is not animated"


def _screenshot(page: Path, png: Path, profile: Path) -> None:
    command = [
        str(browser_or_skip()), "--headless=new", "--no-sandbox", "--disable-gpu",
        "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--enable-unsafe-swiftshader",
        f"--user-data-dir={profile}", "--host-resolver-rules=MAP * ~NOTFOUND",
        "--window-size=800,600", "--virtual-time-budget=1500", f"--screenshot={png}",
        page.resolve().as_uri(),
    ]
    for _attempt in range(2):  # a rare headless hang is retried once
        shutil.rmtree(profile, ignore_errors=True)
        try:
            subprocess.run(command, check=True, capture_output=True, timeout=90)
        except subprocess.TimeoutExpired:
            continue
        if png.is_file():
            return
    pytest.fail(f"chromium wrote no screenshot of {page}")


def test_browser_draws_the_leg(playback_html: Path, tmp_path: Path):
    import matplotlib.image

    png = tmp_path / "shot.png"
    _screenshot(playback_html, png, tmp_path / "profile")
    rgb = matplotlib.image.imread(png)[..., :3]
    assert rgb.shape[:2] == (600, 800)
    colors, counts = np.unique(rgb.reshape(-1, 3), axis=0, return_counts=True)
    background = colors[np.argmax(counts)]
    # The caption sits top right; the leg and the ground are drawn (WebGL) bottom left.
    leg_region = rgb[200:, :400]
    differs = np.any(np.abs(leg_region - background) > 0.1, axis=-1)
    assert differs.mean() > 0.02, f"only {differs.mean():.2%} of the leg region is drawn"


def test_reflex_parsing(tmp_path: Path):
    assert Reflex.parse("0.1, 0.25,0.3").as_tuple() == (0.1, 0.25, 0.3)
    with pytest.raises(ConfigError, match="--reflex"):
        Reflex.parse("0.1,0.2")
    nested = tmp_path / "best.yaml"
    nested.write_text("# reward: 0.8\nreflex: {t1: 0.1, t2: 0.25, theta_r: 0.3}\n")
    assert Reflex.read(nested).as_tuple() == (0.1, 0.25, 0.3)
    flat = tmp_path / "flat.yaml"
    flat.write_text("t1: 0.05\nt2: 0.2\ntheta_r: -0.1\n")
    assert Reflex.read(flat).as_tuple() == (0.05, 0.2, -0.1)
    bad = tmp_path / "bad.yaml"
    bad.write_text("reflex: {t1: 0.1}\n")
    with pytest.raises(ConfigError, match="t1, t2, theta_r"):
        Reflex.read(bad)


def test_cli_bad_options_exit_2(tmp_path: Path, capsys):
    for argv, option in ((["--no-serve"], "--no-serve"),
                         (["--reflex", "1,2", "--html", str(tmp_path / "x.html"), "--no-serve"],
                          "--reflex"),
                         (["--height", "-1", "--html", str(tmp_path / "x.html"), "--no-serve"],
                          "drop_height")):
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2
        assert option in capsys.readouterr().err
    assert not (tmp_path / "x.html").exists()


def test_cli_writes_html(tmp_path: Path, capsys):
    out = tmp_path / "view.html"
    assert main(["--case", "rigid", "--height", "0.05", "--reflex", "0.05,0.1,0.2",
                 "--fps", "50", "--html", str(out), "--no-serve"]) == 0
    text = capsys.readouterr().out
    assert "http://" in text and "peak |link torque|" in text
    assert out.stat().st_size > 500_000


def test_playback_takes_a_reflex_or_the_older_tuple():
    from drake_hopleg.viz.playback import playback_config

    config = _short_config()
    given = playback_config(config, Reflex(0.1, 0.2, 0.3))
    assert given.simulation == config.simulation  # the very trial simulate_drop runs
    assert Reflex.from_config(given) == Reflex(0.1, 0.2, 0.3)
    assert Reflex.from_config(playback_config(config, (0.1, 0.2, 0.3))) == Reflex(0.1, 0.2, 0.3)
    assert Reflex.from_config(playback_config(config)) == Reflex.from_config(config)
    assert Reflex.from_config(config) == Reflex()  # the caller's config is not changed


def test_the_playback_records_the_trial_simulate_drop_runs():
    from drake_hopleg.trial.simulate import simulate_drop
    from drake_hopleg.viz.playback import record_drop

    config = _short_config()
    reflex = Reflex(0.15, 0.25, 0.3)
    recorded = record_drop(config, reflex, frames_per_second=50.0).result.metrics
    simulated = simulate_drop(reflex.applied_to(config)).metrics
    assert recorded.peak_link_torque == simulated.peak_link_torque
    assert recorded.impact_time == simulated.impact_time
    assert recorded.peak_motor_torque_reflected == simulated.peak_motor_torque_reflected


def test_caption_names_the_chart_axes_with_units(playback_html: Path):
    page = playback_html.read_text(encoding="utf-8")
    assert "time since release [s] from 0 to 0.3 s" in page
    assert re.search(r"\|torque\| \[N m\] from 0 to \d+ N m", page)


def test_commands_print_no_drake_warning(tmp_path: Path):
    """A drop and a view, each in a process of its own, print no Drake warning (the benign ones
    are silenced at their source: no default resolution hint, an illustration-only Meshcat)."""
    import sys

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")]))
    commands = {
        "drop": ["drop", "--height", "0.05", "--set", "drop.horizon=0.2", "--no-plot",
                 "--out", str(tmp_path / "drop")],
        "view": ["view", "--height", "0.05", "--set", "drop.horizon=0.2", "--fps", "20",
                 "--html", str(tmp_path / "view.html"), "--no-serve"],
    }
    for name, argv in commands.items():
        done = subprocess.run([sys.executable, "-m", "drake_hopleg.cli", *argv], env=env,
                              cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, (name, done.stderr)
        assert "WARNING:drake" not in done.stderr, (name, done.stderr)
        assert "[warning]" not in done.stderr.lower(), (name, done.stderr)
    assert (tmp_path / "view.html").stat().st_size > 500_000


def test_view_says_no_reflex_once_and_names_the_green_arrow(tmp_path: Path, capsys):
    from drake_hopleg.cli import view

    out = tmp_path / "view.html"
    assert main(["--height", "0.05", "--set", "drop.horizon=0.2", "--fps", "20",
                 "--html", str(out), "--no-serve"]) == 0
    text = capsys.readouterr().out
    assert text.count("no reflex") == 1, text
    assert "green arrow" in view.__doc__ and "red" not in view.__doc__
    # The ContactVisualizer's default arrow colour is green: the help says what one sees.
    from pydrake.multibody.meshcat import ContactVisualizerParams

    color = ContactVisualizerParams().color
    assert (color.r(), color.g(), color.b()) == (0.0, 1.0, 0.0)
    assert "green arrow at the foot" in out.read_text(encoding="utf-8")
