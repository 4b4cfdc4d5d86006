"""The live explorer (`hopleg explore`), driven headless through Meshcat's own API.

Sliders are set with `Meshcat.SetSliderValue`; a button press is the websocket message a
browser sends on a click (``{"type": "button", "name": ...}``), injected with Meshcat's test
hook `_InjectWebsocketMessage`; `Explorer.poll()` then answers it.  The browser test opens the
live page in headless Chromium; without a browser it skips locally and FAILS under CI (env
CI=true), as the playback test does.
"""

from __future__ import annotations

import html
import json
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from hopleg_test_support import browser_or_skip
from pydrake.geometry import Meshcat

from drake_hopleg.cli import drop as drop_command
from drake_hopleg.cli.explore import main
from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.scenario import ConfigError, load_scenario
from drake_hopleg.trial.flight import predicted_touchdown_time
from drake_hopleg.trial.simulate import simulate_drop
from drake_hopleg.viz.explorer import (
    CHART_LABELS_PATH,
    DROP,
    LEARN,
    SAVE,
    SLIDERS,
    Explorer,
    apply_slider_values,
    slider_range,
    slider_values,
)

SHORT = ["drop.horizon=0.3"]  # s: the landing and its settling, not the long rest after it


def _label(field: str) -> str:
    return next(slider.label for slider in SLIDERS if slider.field == field)


def _button_message(name: str) -> bytes:
    """The msgpack map {"type": "button", "name": name} a browser sends on a click."""

    def text(value: str) -> bytes:
        data = value.encode("utf-8")
        assert len(data) < 256
        return (bytes([0xA0 | len(data)]) if len(data) < 32 else bytes([0xD9, len(data)])) + data

    return bytes([0x82]) + text("type") + text("button") + text("name") + text(name)


def press(meshcat, name: str) -> None:
    """Clicks the button `name` as a browser would."""
    before = meshcat.GetButtonClicks(name)
    meshcat._InjectWebsocketMessage(message=_button_message(name))
    assert meshcat.GetButtonClicks(name) == before + 1


@pytest.fixture
def explorer(tmp_path: Path):
    meshcat = Meshcat(port=0)  # a free port
    explorer = Explorer(meshcat, case="compliant", overrides=SHORT,
                        save_path=tmp_path / "explored.yaml", learn_trials=10)
    yield explorer
    explorer.close()


def test_drop_reports_the_tau_of_simulate_drop_and_the_saved_yaml_reproduces_it(
        explorer: Explorer, tmp_path: Path):
    meshcat = explorer.meshcat
    settings = {"drop.drop_height": 0.15, "transmission.stiffness": 2000.0,
                "controller.position_stiffness": 800.0, "controller.position_damping": 12.5,
                "reflex.t1 - impact": 0.004, "reflex.t2 - t1": 0.1, "reflex.theta_r": 0.2,
                "controller.current_limit_enabled": 1.0}
    shown = {field: meshcat.SetSliderValue(_label(field), value)
             for field, value in settings.items()}
    assert shown == pytest.approx(settings, abs=1e-12)
    press(meshcat, DROP)
    assert explorer.poll() == ["sliders", DROP]

    expected = load_scenario("compliant", overrides=SHORT + [
        "drop.drop_height=0.15", "transmission.stiffness=2000.0",
        "controller.position_stiffness=800.0", "controller.position_damping=12.5",
        "controller.current_limit_enabled=true"])
    t1 = predicted_touchdown_time(expected) + shown["reflex.t1 - impact"]
    expected.reflex.t1, expected.reflex.t2 = t1, t1 + shown["reflex.t2 - t1"]
    expected.reflex.theta_r = shown["reflex.theta_r"]
    report = explorer.report
    assert report.config == expected
    assert report.config.simulation.fidelity == "accurate"
    tau = simulate_drop(expected).metrics.peak_link_torque
    assert report.tau_max == tau  # the very trial simulate_drop runs
    assert 50.0 < tau < 400.0 and not report.result.metrics.failed
    assert f"tau* = {tau:.1f} N m" in explorer.lines[1]  # the text in the page
    assert any(line.startswith(("SAFE", "UNSAFE")) for line in explorer.lines)
    assert report.wall_time < 30.0
    for label in ("time", "torque", "link_limit", "motor_limit"):  # the chart's axes, limits
        assert meshcat.HasPath(f"{CHART_LABELS_PATH}/{label}")

    press(meshcat, SAVE)
    assert explorer.poll() == [SAVE]
    saved = explorer.save_path
    out = tmp_path / "drop"
    assert drop_command.main(["--config", str(saved), "--out", str(out), "--no-plot"]) == 0
    metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["peak_link_torque"] == tau  # `hopleg drop --config` reproduces it exactly


def test_sliders_clamp_to_the_allowed_ranges(explorer: Explorer):
    meshcat = explorer.meshcat
    for slider in SLIDERS:
        lo, hi = slider_range(slider)
        assert (lo, hi) == (max(lo, slider.lo), min(hi, slider.hi))
        assert meshcat.SetSliderValue(slider.label, 1e12) == pytest.approx(hi)
        assert meshcat.SetSliderValue(slider.label, -1e12) == pytest.approx(lo)
    kh = _label("transmission.stiffness")
    assert 0.0 < slider_range(next(s for s in SLIDERS if s.label == kh))[0]  # Kh > 0 (open)
    base = load_scenario("compliant")
    for pick in (0, 1):  # every corner of the sliders is a valid scenario
        values = {slider.label: slider_range(slider)[pick] for slider in SLIDERS}
        config = apply_slider_values(base, values)
        assert config.transmission.stiffness == values[kh]
    with pytest.raises(ConfigError, match="controller.position_damping"):
        apply_slider_values(base, {_label("controller.position_damping"): -1.0})


def test_slider_values_round_trip_a_scenario():
    config = load_scenario("rigid", overrides=["drop.drop_height=0.12", "reflex.t1=0.16",
                                               "reflex.t2=0.3", "reflex.theta_r=0.25"])
    values = slider_values(config)
    assert values[_label("reflex.t1 - impact")] == pytest.approx(
        0.16 - predicted_touchdown_time(config))
    again = apply_slider_values(load_scenario("rigid"), values)
    assert again.reflex.t1 == pytest.approx(0.16, abs=1e-12)
    assert again.reflex.t2 == pytest.approx(0.3, abs=1e-12)
    assert (again.drop.drop_height, again.transmission.stiffness) == (0.12, 6000.0)
    assert apply_slider_values(config, values) == config  # its own sliders: exactly itself
    # A new drop height keeps the onset relative to the (new) predicted impact.
    values[_label("drop.drop_height")] = 0.3
    higher = apply_slider_values(config, values)
    assert higher.reflex.t1 - predicted_touchdown_time(higher) == pytest.approx(
        0.16 - predicted_touchdown_time(config), abs=1e-12)
    assert higher.reflex.t2 - higher.reflex.t1 == pytest.approx(0.3 - 0.16, abs=1e-12)


def test_an_unstable_setting_shows_the_failure_reason(tmp_path: Path):
    # Kp = 4000 N m/rad without damping: the drive rings in a limit cycle after the landing
    # (seen within the scenario's 0.5 s horizon).
    meshcat = Meshcat(port=0)
    explorer = Explorer(meshcat, save_path=tmp_path / "explored.yaml")
    meshcat.SetSliderValue(_label("controller.position_stiffness"), 4000.0)
    meshcat.SetSliderValue(_label("controller.position_damping"), 0.0)
    press(meshcat, DROP)
    explorer.poll()
    assert explorer.report.result.metrics.failed
    assert explorer.lines[1].startswith("UNSTABLE")
    assert any("did not settle" in line for line in explorer.lines)
    assert not any(line.startswith("tau* =") for line in explorer.lines)
    explorer.close()


def test_the_case_buttons_load_the_paper_cases(explorer: Explorer):
    meshcat = explorer.meshcat
    press(meshcat, "rigid case")
    assert explorer.poll() == ["rigid case"]
    assert meshcat.GetSliderValue(_label("transmission.stiffness")) == 6000.0
    assert meshcat.GetSliderValue(_label("controller.position_stiffness")) == 2000.0
    assert explorer.config.transmission.stiffness == 6000.0
    assert explorer.config.drop.horizon == 0.3  # the overrides stay
    press(meshcat, "compliant case")
    explorer.poll()
    assert explorer.config.transmission.stiffness == 930.0


def test_learn_quick_is_bounded_and_sets_the_reflex(explorer: Explorer):
    meshcat = explorer.meshcat
    start = time.perf_counter()
    press(meshcat, LEARN)
    assert explorer.poll() == [LEARN]
    assert time.perf_counter() - start < 120.0
    theta = meshcat.GetSliderValue(_label("reflex.theta_r"))
    assert theta > 0.0 and explorer.config.reflex.theta_r == pytest.approx(theta, abs=0.005)
    learned = explorer.learned.reflex  # the sliders stand for the exact learned reflex
    assert Reflex.from_config(explorer.config) == learned
    assert explorer.lines[0].startswith("reflex learned in") and "10 RLPF" in explorer.lines[0]
    # The replayed drop is the learned reflex's, at the accurate fidelity.
    assert explorer.report.tau_max == simulate_drop(explorer.config).metrics.peak_link_torque


def test_cli_serves_and_stops(tmp_path: Path, capsys):
    assert main(["--port", "0", "--duration", "0", "--set", "drop.horizon=0.3",
                 "--save", str(tmp_path / "s.yaml")]) == 0
    text = capsys.readouterr().out
    assert "explorer at http://" in text and "tau* = " in text and "stopped (duration)" in text


@pytest.mark.parametrize(("argv", "needle"), [
    (["--port", "70000"], "--port"),
    (["--set", "transmission.stiffness=-1"], "transmission.stiffness"),
    (["--learn-trials", "0"], "--learn-trials"),
    (["--duration", "-1"], "--duration"),
])
def test_cli_bad_options_exit_2(argv, needle, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert needle in capsys.readouterr().err


def _chromium(url: str, profile: Path, *extra: str) -> subprocess.CompletedProcess:
    command = [
        str(browser_or_skip()), "--headless=new", "--no-sandbox", "--disable-gpu",
        "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--enable-unsafe-swiftshader",
        f"--user-data-dir={profile}", "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE localhost",
        "--window-size=800,600", "--virtual-time-budget=3000", *extra, url,
    ]
    for _attempt in range(2):  # a rare headless hang is retried once
        shutil.rmtree(profile, ignore_errors=True)
        try:
            return subprocess.run(command, check=True, capture_output=True, text=True,
                                  timeout=90)
        except subprocess.TimeoutExpired:
            continue
    pytest.fail(f"chromium did not finish on {url}")


def test_browser_shows_the_sliders_and_the_leg(explorer: Explorer, tmp_path: Path):
    import matplotlib.image

    browser_or_skip()
    assert explorer.drop() is not None
    url = explorer.meshcat.web_url()
    page = _chromium(url, tmp_path / "profile", "--dump-dom").stdout
    for name in [slider.label for slider in SLIDERS] + [DROP, LEARN, SAVE, "rigid case"]:
        assert html.escape(name, quote=False) in page, f"{name!r} is not in the page"
    png = tmp_path / "shot.png"
    _chromium(url, tmp_path / "profile", f"--screenshot={png}")
    rgb = matplotlib.image.imread(png)[..., :3]
    assert rgb.shape[:2] == (600, 800)
    colors, counts = np.unique(rgb.reshape(-1, 3), axis=0, return_counts=True)
    background = colors[np.argmax(counts)]
    # The leg is drawn (WebGL) left of the chart, above the ground; the text pane top right.
    leg_region, text_region = rgb[100:530, :320], rgb[40:250, 400:]
    for name, region, least in (("leg", leg_region, 0.03), ("text", text_region, 0.3)):
        drawn = np.any(np.abs(region - background) > 0.1, axis=-1).mean()
        assert drawn > least, f"only {drawn:.2%} of the {name} region is drawn"


def test_scene_text_draws_the_lines_and_the_emphasis(tmp_path: Path):
    import matplotlib.image

    from drake_hopleg.viz.scene_text import show_label, show_text

    meshcat = Meshcat(port=0)
    obj = show_text(meshcat, ["title", "plain line", "UNSAFE: red line"], folder=tmp_path,
                    path="/text", x0=0.0, z0=0.0, width=0.8, height=0.4, y=-0.1,
                    emphasis={"UNSAFE": (0.8, 0.0, 0.0)})
    assert meshcat.HasPath("/text") and obj.is_file()
    assert "map_Ke" in obj.with_suffix(".mtl").read_text(encoding="utf-8")
    rgb = matplotlib.image.imread(obj.with_suffix(".png"))[..., :3]
    assert rgb.shape[:2] == (320, 640)  # 800 px per metre
    ink = np.all(rgb < 0.3, axis=-1).mean()
    red = ((rgb[..., 0] > 0.6) & (rgb[..., 1] < 0.3) & (rgb[..., 2] < 0.3)).mean()
    assert 0.002 < ink < 0.2 and 0.0005 < red < 0.1
    show_text(meshcat, ["again"], folder=tmp_path, path="/text", x0=0.0, z0=0.0, width=0.8,
              height=0.4, y=-0.1)
    assert len(list(tmp_path.glob("text_*.png"))) == 1  # the older pane's files are gone
    show_label(meshcat, "/label", "0.5 s", folder=tmp_path, x=1.0, z=0.0, height=0.03,
               align="right", y=-0.1)
    assert meshcat.HasPath("/label")
    mtl = next(tmp_path.glob("label_*.mtl")).read_text(encoding="utf-8")
    assert "map_d" in mtl  # the text is the alpha map: no background over the chart
