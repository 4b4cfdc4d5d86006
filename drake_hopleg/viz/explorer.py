"""The live explorer: drag the stiffness, the gains and the reflex, press "drop", see the landing.

`Explorer` puts sliders and buttons into Drake's own Meshcat (`Meshcat.AddSlider`, `AddButton`)
and answers them from `poll()`, one step of the loop `run()` repeats:

- sliders (`SLIDERS`): drop height, K_h (transmission.stiffness), the outer PD gains K_p and K_d
  (controller.position_stiffness, position_damping), the reflex (its onset t1 relative to the
  predicted impact of the closed-form fall, `trial.flight.predicted_touchdown_time`, its
  duration t2 - t1 and its height theta_r) and the drive's current limit (0 off, 1 on).  Every
  range is the slider's physical span clamped to the field's allowed range (`slider_range`,
  the ``lo``/``hi`` metadata of `drake_hopleg.scenario`);
- buttons: "compliant case" / "rigid case" (the case selector: loads the named scenario, with
  the --config file and --set overrides over it), "drop", "learn reflex (quick)" and "save
  scenario".

"drop" simulates the scenario at the accurate fidelity and replays it with
`drake_hopleg.viz.playback.record_drop` (the leg, the green contact force arrow, the torque chart
of |link torque| and |motor torque| against their limits); the result (tau*, the peak motor
torque and current with their limits and margins from `trial.safety.safety_check`, the sampled
peak GRF, safe or unsafe) is written into the page as text.  Meshcat draws no text, so the text
is rendered to a PNG (matplotlib, Agg) and shown as the texture of a flat OBJ mesh above the
chart (`drake_hopleg.viz.scene_text`); the chart's axes and limit lines get labels with their
units (`show_chart_labels`).  A failed drop (`trial.metrics.PhysicsCheck`: diverged, a limit
cycle, the foot through the ground...) shows its reason instead of a result.  "learn reflex
(quick)" runs RLPF for `LEARN_TRIALS` trials at the fast fidelity with the accurate re-check
(`landing.learn.learn_best_reflex`; a fixed budget, a few seconds), sets the reflex sliders to
the best reflex and drops it.  "save scenario" writes the scenario as YAML (`save_config`):
``hopleg drop --config FILE`` reproduces the drop (the same tau*).
"""

from __future__ import annotations

import copy
import dataclasses
import shutil
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drake_hopleg.landing.reflex import DURATION_BOUNDS, THETA_R_BOUNDS, Reflex
from drake_hopleg.scenario import (
    CASES,
    ConfigError,
    Scenario,
    load_scenario,
    save_config,
    validate,
)
from drake_hopleg.trial.flight import predicted_touchdown_time
from drake_hopleg.viz.scene_text import show_label, show_text

LEARN_TRIALS = 40  # RLPF trials of "learn reflex (quick)" (about 4 s at the fast fidelity)
FRAMES_PER_SECOND = 100.0  # recorded frames per simulated second of a "drop"
TEXT_PATH = "/hopleg_explorer/text"  # meshcat path of the text pane
# The text pane, in world metres on the x-z plane: above the torque chart of the playback.
TEXT_X0, TEXT_Z0, TEXT_WIDTH, TEXT_HEIGHT = 0.40, 0.63, 0.95, 0.48
TEXT_Y = -0.25  # in front of the leg and the chart (the camera looks along +y)
# Lines of the text pane drawn bold in a colour: the verdict.
VERDICT_COLORS = {"UNSAFE": (0.75, 0.05, 0.05), "UNSTABLE": (0.75, 0.05, 0.05),
                  "SAFE": (0.05, 0.45, 0.1)}
CHART_LABELS_PATH = "/hopleg_explorer/chart_labels"  # meshcat path of the chart's labels
CHART_LABEL_Y = -0.22  # between the chart (-0.2) and the camera

# The sliders' derived (non-Scenario) quantities.
T1_AFTER_IMPACT = "reflex.t1 - impact"
DURATION = "reflex.t2 - t1"
DROP, LEARN, SAVE = "drop", "learn reflex (quick)", "save scenario"
CASE_BUTTONS = {f"{case} case": case for case in CASES}


@dataclass(frozen=True)
class Slider:
    """One slider: its label in the page (short, with the unit: the page gives a label about
    14 characters), what it sets and its physical span.

    Attributes:
        label: the name shown in the page (and passed to Meshcat).
        field: the dotted Scenario field, or T1_AFTER_IMPACT / DURATION.
        lo, hi: the physical span of the slider (clamped further by `slider_range`).
        step: the slider's increment.
    """

    label: str
    field: str
    lo: float
    hi: float
    step: float


SLIDERS = (
    Slider("height [m]", "drop.drop_height", 0.0, 0.5, 0.005),
    Slider("Kh [N m/rad]", "transmission.stiffness", 100.0, 10000.0, 10.0),
    Slider("Kp [N m/rad]", "controller.position_stiffness", 0.0, 4000.0, 10.0),
    Slider("Kd [N m s/rad]", "controller.position_damping", 0.0, 50.0, 0.5),
    Slider("t1 - impact [s]", T1_AFTER_IMPACT, -0.2, 0.2, 0.001),
    Slider("duration [s]", DURATION, *DURATION_BOUNDS, 0.005),
    Slider("theta_r [rad]", "reflex.theta_r", *THETA_R_BOUNDS, 0.01),
    Slider("current limit", "controller.current_limit_enabled", 0.0, 1.0, 1.0),  # 0 off, 1 on
)


def _field(field_name: str) -> dataclasses.Field | None:
    """The dataclass field of a dotted Scenario name (None for a derived quantity)."""
    group, _, name = field_name.partition(".")
    fields = {f.name: f for f in dataclasses.fields(Scenario)}
    if group not in fields or not name:
        return None
    sub = fields[group].default_factory()
    return next((f for f in dataclasses.fields(sub) if f.name == name), None)


def slider_range(slider: Slider) -> tuple[float, float]:
    """The slider's span [lo, hi] clamped to its field's allowed range (an open bound moves in
    by one step), in the field's unit."""
    lo, hi = slider.lo, slider.hi
    f = _field(slider.field)
    if f is not None:
        meta = f.metadata
        if meta.get("lo") is not None:
            lo = max(lo, meta["lo"] + (slider.step if meta.get("lo_open") else 0.0))
        if meta.get("hi") is not None:
            hi = min(hi, meta["hi"] - (slider.step if meta.get("hi_open") else 0.0))
    if not lo < hi:
        raise ValueError(f"slider {slider.label!r}: empty range [{lo}, {hi}]")
    return lo, hi


def slider_values(config: Scenario) -> dict[str, float]:
    """The exact value of every slider for `config` (an inactive reflex: t1 at the impact,
    zero duration and height)."""
    reflex = Reflex.from_config(config)
    impact = predicted_touchdown_time(config)
    values = {}
    for slider in SLIDERS:
        if slider.field == T1_AFTER_IMPACT:
            value = reflex.t1 - impact if reflex.active else 0.0
        elif slider.field == DURATION:
            value = reflex.duration if reflex.active else 0.0
        else:
            group, name = slider.field.split(".")
            value = float(getattr(getattr(config, group), name))
        values[slider.label] = value
    return values


def apply_slider_values(base: Scenario, values: dict[str, float]) -> Scenario:
    """A validated copy of `base` with the slider `values` (label -> value) set.

    The reflex starts `T1_AFTER_IMPACT` after the predicted impact of the new drop height and
    lasts `DURATION`; with theta_r = 0 or a zero duration it is no reflex (0, 0, 0).  When the
    reflex sliders and the drop height are those of `base`, its reflex is kept as it is (no
    round-off in t1, t2).

    Raises:
        ConfigError: a value outside its field's allowed range, naming the field.
    """
    config = copy.deepcopy(base)
    by_field = {slider.field: values[slider.label] for slider in SLIDERS if slider.label in values}
    for field_name, value in by_field.items():
        if field_name in (T1_AFTER_IMPACT, DURATION):
            continue
        group, name = field_name.split(".")
        if name == "current_limit_enabled":
            value = bool(round(value))
        setattr(getattr(config, group), name, value)
    shape = slider_values(base)
    offset = by_field.get(T1_AFTER_IMPACT, shape[_label(T1_AFTER_IMPACT)])
    duration = by_field.get(DURATION, shape[_label(DURATION)])
    theta_r = config.reflex.theta_r
    unchanged = (offset, duration, theta_r, config.drop.drop_height) == (
        shape[_label(T1_AFTER_IMPACT)], shape[_label(DURATION)], base.reflex.theta_r,
        base.drop.drop_height)
    if unchanged and Reflex.from_config(base).active:
        config.reflex.t1, config.reflex.t2 = base.reflex.t1, base.reflex.t2
    elif theta_r != 0.0 and duration > 0.0:
        t1 = max(0.0, predicted_touchdown_time(config) + offset)
        config.reflex.t1, config.reflex.t2 = t1, t1 + duration
    else:
        config.reflex.t1 = config.reflex.t2 = config.reflex.theta_r = 0.0
    return validate(config)


def _label(field_name: str) -> str:
    return next(slider.label for slider in SLIDERS if slider.field == field_name)


@dataclass(frozen=True)
class DropReport:
    """What the page shows after a "drop".

    Attributes:
        config: the scenario simulated.
        result: its `DropResult` (accurate fidelity).
        verdict: its `SafetyVerdict`.
        lines: the text shown in the page.
        wall_time: seconds from the press to the published replay [s].
    """

    config: Scenario
    result: Any
    verdict: Any
    lines: tuple[str, ...]
    wall_time: float

    @property
    def tau_max(self) -> float:
        """tau*, the peak |link torque| [N m]."""
        return float(self.result.metrics.peak_link_torque)


def report_lines(result, verdict, *, label: str) -> list[str]:
    """The text of a drop: tau*, motor torque, current and GRF, safe or unsafe with the margins
    (or the failure reason when the drop failed)."""
    config, m = result.config, result.metrics
    reflex = Reflex.from_config(config)
    shape = reflex.describe()
    if reflex.active:
        after = 1e3 * (reflex.t1 - predicted_touchdown_time(config))
        shape = f"reflex t1 {reflex.t1:.3f} s (impact {after:+.0f} ms), t2 {reflex.t2:.3f} s, " \
                f"theta_r {reflex.theta_r:.3f} rad"
    lines = [f"{label}, accurate fidelity: {shape}"]
    if m.failed:
        lines.append("UNSTABLE: no result for this setting")
        lines += [f"  {part.strip()}" for part in m.reason.split(";")]
        return lines
    margins = verdict.margins()
    N = config.transmission.gear_ratio
    drive = "on" if config.controller.current_limit_enabled else "off"
    lines += [
        f"tau* = {m.peak_link_torque:.1f} N m   limit {verdict.link_torque_limit:g} N m   "
        f"margin {100 * margins['link_torque']:+.1f} %",
        f"motor torque {verdict.peak_motor_torque:.3f} N m ({N * verdict.peak_motor_torque:.0f}"
        f" N m at the link)   limit {verdict.motor_torque_limit:g} N m   "
        f"margin {100 * margins['motor_torque']:+.1f} %",
        f"current {verdict.peak_current:.1f} A   limit {verdict.current_limit:g} A (clamp "
        f"{drive})   margin {100 * margins['current']:+.1f} %",
        f"peak GRF {m.sampled_peak_grf:.0f} N (sampled)   impact {m.impact_time * 1e3:.1f} ms "
        "after release",
        "SAFE landing" if verdict.safe else "UNSAFE: " + "; ".join(verdict.violations),
        "chart: blue |link torque|, orange |motor torque| at the link; thin lines: their "
        "limits; grey line: impact",
    ]
    return lines


def show_chart_labels(meshcat, result, *, folder: Path) -> None:
    """Names the playback's torque chart in the scene: the time axis (0 to the horizon, time
    since release [s]), the torque axis (|torque| [N m] and its top value) and the two limit
    lines (link torque limit, motor limit at the link) in their colours."""
    from drake_hopleg.trial.safety import motor_limit_at_link
    from drake_hopleg.viz.playback import (
        CHART_HEIGHT,
        CHART_WIDTH,
        CHART_X0,
        CHART_Z0,
        LINK_COLOR,
        MOTOR_COLOR,
        chart_scale,
    )

    config = result.config
    scale = chart_scale(result)  # m of chart per N m: the playback's own
    size = 0.028
    x1 = CHART_X0 + CHART_WIDTH
    below = CHART_Z0 - size - 0.008
    labels = [
        ("t0", "0", CHART_X0, below, "center", (0.1, 0.1, 0.1)),
        ("t1", f"{config.drop.horizon:g} s", x1, below, "center", (0.1, 0.1, 0.1)),
        ("time", "time since release [s]", CHART_X0 + 0.5 * CHART_WIDTH, below, "center",
         (0.1, 0.1, 0.1)),
        ("torque", f"|torque| [N m], 0 to {CHART_HEIGHT / scale:.0f}", CHART_X0 + 0.01,
         CHART_Z0 + CHART_HEIGHT - size - 0.004, "left", (0.1, 0.1, 0.1)),
        ("link_limit", f"link torque limit {config.safety.link_torque_limit:g} N m", x1,
         CHART_Z0 + scale * config.safety.link_torque_limit + 0.004, "right", LINK_COLOR),
        ("motor_limit", f"motor limit {motor_limit_at_link(config):g} N m at the link", x1,
         CHART_Z0 + scale * motor_limit_at_link(config) + 0.004, "right", MOTOR_COLOR),
    ]
    for name, text, x, z, align, color in labels:
        show_label(meshcat, f"{CHART_LABELS_PATH}/{name}", text, folder=folder, x=x, z=z,
                   height=size, color=color, align=align, y=CHART_LABEL_Y)


ALL_INTERFACES = ("*", "0.0.0.0", "::")


def start_meshcat(*, host: str = "localhost", port: int | None = None) -> tuple[Any, str]:
    """A Meshcat for the explorer, listening on `host` (default: this machine only) at `port`
    (None: the first free one from 7000; 0: any free one), and where it listens, in words.

    Raises:
        OSError: the port is taken (or `host` cannot be listened on): one line that names
            them and says how to choose another.
    """
    from pydrake.geometry import Meshcat, MeshcatParams

    params = MeshcatParams(host=host, port=port, show_stats_plot=False)
    try:
        meshcat = Meshcat(params)
    except RuntimeError as err:
        taken = (f"port {port} is in use on {host}" if port
                 else f"no free port from 7000 on {host}")
        raise OSError(f"--port: Meshcat cannot listen there ({taken}, or --host {host} is not "
                      "an interface of this machine): choose another with --port P, or "
                      f"--port 0 for any free port ({err})") from err
    where = (f"listening on every interface at port {meshcat.port()}: anyone who can reach "
             "this machine can drive it" if host in ALL_INTERFACES
             else f"listening on {host} only, port {meshcat.port()}; --host 0.0.0.0 exposes it")
    return meshcat, where


class Explorer:
    """Sliders and buttons on a Meshcat that set, drop, learn and save a scenario.

    Args:
        meshcat: the Meshcat to use (its controls are added here, removed by `close`).
        case: the named scenario the sliders start from ("compliant" or "rigid").
        config_text: a YAML text loaded over each case (a --config file).
        overrides: dotted FIELD=VALUE assignments loaded after it (--set).
        save_path: the YAML file "save scenario" writes.
        learn_trials: RLPF trials of "learn reflex (quick)".
        frames_per_second: recorded frames per simulated second of a replay.

    Raises:
        ConfigError: the case, the text or an override is invalid (naming the field).
    """

    def __init__(self, meshcat, *, case: str = "compliant", config_text: str | None = None,
                 overrides: Sequence[str] = (),
                 save_path: str | Path = "explorer_scenario.yaml",
                 learn_trials: int = LEARN_TRIALS,
                 frames_per_second: float = FRAMES_PER_SECOND):
        if isinstance(learn_trials, bool) or not isinstance(learn_trials, int) \
                or not 1 <= learn_trials <= 1000:
            raise ConfigError(f"learn_trials: must be an integer in [1, 1000], got "
                              f"{learn_trials!r}")
        if not frames_per_second > 0.0:
            raise ConfigError(f"frames_per_second: must be > 0, got {frames_per_second!r}")
        self.meshcat = meshcat
        self.save_path = Path(save_path)
        self.learn_trials = learn_trials
        self.frames_per_second = frames_per_second
        self._config_text = config_text
        self._overrides = tuple(overrides)
        self._folder = Path(tempfile.mkdtemp(prefix="hopleg_explorer_"))
        self.report: DropReport | None = None
        self.learned = None  # the last LearnedReflex of "learn reflex (quick)"
        self.lines: list[str] = []
        self.case = case
        self._base = self._case_scenario(case)
        self._values = slider_values(self._base)  # the exact value each slider stands for
        self._shown: dict[str, float] = {}  # what each slider showed when last read or set
        for slider in SLIDERS:
            lo, hi = slider_range(slider)
            self._shown[slider.label] = meshcat.AddSlider(
                name=slider.label, min=lo, max=hi, step=slider.step,
                value=min(max(self._values[slider.label], lo), hi))
        self._buttons = (*CASE_BUTTONS, DROP, LEARN, SAVE)
        for name in self._buttons:
            meshcat.AddButton(name)
        self._clicks = dict.fromkeys(self._buttons, 0)
        self._show([f"{case} case: set the sliders, then press \"drop\"",
                     "open the controls (top right) for the sliders and buttons"])

    def _case_scenario(self, case: str) -> Scenario:
        return load_scenario(case, text=self._config_text, overrides=self._overrides)

    def _show(self, lines: list[str]) -> None:
        self.lines = list(lines)
        show_text(self.meshcat, self.lines, folder=self._folder, path=TEXT_PATH, x0=TEXT_X0,
                  z0=TEXT_Z0, width=TEXT_WIDTH, height=TEXT_HEIGHT, y=TEXT_Y,
                  emphasis=VERDICT_COLORS)

    @property
    def config(self) -> Scenario:
        """The scenario the sliders set now (validated).

        Raises:
            ConfigError: a slider combination outside the allowed ranges.
        """
        return apply_slider_values(self._base, self._values)

    def _read_sliders(self) -> bool:
        """Takes each slider the user moved (its value differs from the one last seen); True
        when one moved."""
        moved = False
        for slider in SLIDERS:
            value = self.meshcat.GetSliderValue(slider.label)
            if value != self._shown[slider.label]:
                self._values[slider.label] = value
                self._shown[slider.label] = value
                moved = True
        return moved

    def _set_sliders(self, values: dict[str, float]) -> None:
        self._values = dict(values)
        for slider in SLIDERS:
            self._shown[slider.label] = self.meshcat.SetSliderValue(slider.label,
                                                                    values[slider.label])

    def poll(self) -> list[str]:
        """One step of the loop: reads the sliders and answers the buttons pressed since the
        last poll (case, then learn, drop, save).  Returns what it did ("sliders", button
        names)."""
        done = ["sliders"] if self._read_sliders() else []
        pressed = []
        for name in self._buttons:
            clicks = self.meshcat.GetButtonClicks(name)
            if clicks > self._clicks[name]:
                pressed.append(name)
            self._clicks[name] = clicks
        for name in pressed:
            if name in CASE_BUTTONS:
                self.select_case(CASE_BUTTONS[name])
        if LEARN in pressed:
            self.learn()
        elif DROP in pressed:
            self.drop()
        if SAVE in pressed:
            self.save()
        return done + pressed

    def select_case(self, case: str) -> None:
        """Loads the named scenario (with the --config text and overrides) into the sliders."""
        self._base = self._case_scenario(case)
        self.case = case
        self._set_sliders(slider_values(self._base))
        self._show([f"{case} case loaded: press \"drop\""])

    def drop(self) -> DropReport | None:
        """Simulates the sliders' scenario at the accurate fidelity, replays it in the page and
        shows its result (None, and the reason shown, when the sliders' values are invalid)."""
        from drake_hopleg.trial.safety import safety_check
        from drake_hopleg.trial.simulate import with_fidelity
        from drake_hopleg.viz.playback import record_drop

        start = time.perf_counter()
        try:
            config = with_fidelity(self.config, "accurate")
        except ConfigError as err:
            self._show(["invalid setting, no drop:", str(err)])
            return None
        recording = record_drop(config, meshcat=self.meshcat,
                                frames_per_second=self.frames_per_second)
        result = recording.result
        verdict = safety_check(result, config)
        lines = report_lines(result, verdict, label=f"{self.case} case")
        wall = time.perf_counter() - start
        lines.append(f"simulated and replayed in {wall:.2f} s")
        self.report = DropReport(config=config, result=result, verdict=verdict,
                                 lines=tuple(lines), wall_time=wall)
        show_chart_labels(self.meshcat, result, folder=self._folder)
        self._show(lines)
        return self.report

    def learn(self) -> DropReport | None:
        """RLPF for `learn_trials` trials at the fast fidelity, the best candidates re-checked
        at the accurate one (`learn_best_reflex`); sets the reflex sliders to the best reflex
        and drops it."""
        from drake_hopleg.landing.learn import learn_best_reflex

        try:
            config = self.config
        except ConfigError as err:
            self._show(["invalid setting, nothing learned:", str(err)])
            return None
        self._show([f"learning a reflex: {self.learn_trials} RLPF trials ..."])
        try:
            learned = learn_best_reflex(config, trials=self.learn_trials, seed=config.seed)
        except ValueError as err:  # e.g. the scenario's own drop is broken
            self._show(["no reflex learned:", str(err)])
            return None
        self.learned = learned
        self._base = learned.reflex.applied_to(config)  # the sliders stand for it exactly
        self._set_sliders(slider_values(self._base))
        report = self.drop()
        if report is not None:
            self._show([f"reflex learned in {learned.elapsed_s:.1f} s: {self.learn_trials} RLPF "
                        f"trials, {learned.source}", *report.lines])
        return report

    def save(self, path: str | Path | None = None) -> Path | None:
        """Writes the sliders' scenario as YAML; ``hopleg drop --config FILE`` reproduces it."""
        path = Path(path) if path is not None else self.save_path
        try:
            save_config(self.config, path)
        except ConfigError as err:
            self._show(["invalid setting, not saved:", str(err)])
            return None
        except OSError as err:
            self._show([f"could not save {path}: {err.strerror}"])
            return None
        self._show([*self.lines[:12], f"saved {path}: hopleg drop --config {path}"])
        return path

    def run(self, *, duration: float | None = None, max_idle: float | None = None,
            period: float = 0.05) -> str:
        """Polls until Ctrl+C, or `duration` [s] has passed, or nothing happened (no slider
        moved, no button pressed) for `max_idle` [s]; returns why it stopped."""
        start = last = time.monotonic()
        try:
            while True:
                if self.poll():
                    last = time.monotonic()
                now = time.monotonic()
                if duration is not None and now - start >= duration:
                    return "duration"
                if max_idle is not None and now - last >= max_idle:
                    return "idle"
                time.sleep(period)
        except KeyboardInterrupt:
            return "interrupted"

    def close(self) -> None:
        """Removes the controls and the text pane and deletes the pane's files."""
        self.meshcat.DeleteAddedControls()
        self.meshcat.Delete(TEXT_PATH)
        self.meshcat.Delete(CHART_LABELS_PATH)
        shutil.rmtree(self._folder, ignore_errors=True)

