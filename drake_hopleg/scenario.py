"""Typed configuration of a drop trial, with every default number and its source.

Every physical number of the model lives here, once, as a dataclass field whose metadata carries
its unit, its source tag, its allowed range and its reason (``docs/parameters.md`` is generated
from it):

- ``[P]`` stated in the paper (Dallali et al., Humanoids 2014),
- ``[S]`` from a related public source (datasheet, public re-implementation),
- ``[A]`` an assumption of this project (its reason in the field's doc).

Configs load from and save to YAML with ``pydrake.common.yaml`` (``load_config`` / ``save_config``);
unknown keys, wrong types and out-of-range values raise :class:`ConfigError` naming the dotted
field (e.g. ``transmission.stiffness``) and its allowed range.

Sign conventions used throughout the project (SI units):

- ``z`` is the height of the slider carriage (up is positive).
- ``q_hip`` is the thigh angle from the downward vertical, positive swinging the thigh forward (+x).
- ``q_knee`` is the knee flexion angle, positive = more flexion; 90 deg at the start of a drop.
- The link (transmission) torque ``tau`` acts on the shank about the knee axis in the +q_knee
  direction: ``tau > 0`` pushes the knee towards more flexion, ``tau < 0`` extends it.  Standing on
  the ground the load tries to flex the knee, so the transmission holds it with ``tau < 0``.
- Motor angle ``theta_m`` is on the motor side of the gear, ``theta_m / N`` in knee units.
- Voltage and current are positive when they drive the knee towards flexion.
"""

import copy
import dataclasses
import math
import typing
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from drake_hopleg.results import atomic_write_text
from drake_hopleg.yaml_loader import (
    ConfigError,
    expect_bool,
    expect_integer,
    expect_number,
    load_yaml,
    read_yaml_text,
)


def _param(
    default: Any,
    *,
    unit: str,
    tag: str,
    doc: str,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
) -> Any:
    """A dataclass field with unit, source tag, documentation and allowed range [lo, hi]."""
    return field(
        default=default,
        metadata=dict(unit=unit, tag=tag, doc=doc, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open),
    )


@dataclass
class LegConfig:
    """Geometry, masses and passive joint damping of the planar leg (eq. 1).

    These are structural: they are written into the URDF, so changing one rebuilds the diagram.
    """

    thigh_length: float = _param(0.312, unit="m", tag="[S]", lo=0.05, hi=2.0,
                                 doc="hip to knee, public re-implementation of the paper")
    shank_length: float = _param(0.434, unit="m", tag="[S]", lo=0.05, hi=2.0,
                                 doc="knee to foot-sphere centre")
    foot_radius: float = _param(0.02, unit="m", tag="[A]", lo=0.001, hi=0.2, lo_open=False,
                                doc="foot sphere; clearance is measured at its lowest point")
    base_mass: float = _param(7.18, unit="kg", tag="[A]", lo=0.0, hi=1e3, lo_open=True,
                              doc="slider carriage + hip housing (total 12.68 kg [P])")
    thigh_mass: float = _param(4.50, unit="kg", tag="[A]", lo=0.0, hi=1e3, lo_open=True,
                               doc="thigh with motors M1, M2 near hip level")
    shank_mass: float = _param(1.00, unit="kg", tag="[P]", lo=0.0, hi=1e3, lo_open=True,
                               doc="the 1 kg shank of Fig. 5 (foot included)")
    thigh_com: float = _param(0.092, unit="m", tag="[A]", lo=0.0, hi=2.0,
                              doc="thigh centre of mass from the hip, along the thigh")
    shank_com: float = _param(0.20, unit="m", tag="[A]", lo=0.0, hi=2.0,
                              doc="shank centre of mass from the knee, along the shank")
    thigh_inertia: float = _param(0.035, unit="kg m^2", tag="[A]", lo=0.0, hi=1e2, lo_open=True,
                                  doc="thigh moment of inertia about its CoM (pitch axis)")
    shank_inertia: float = _param(0.016, unit="kg m^2", tag="[A]", lo=0.0, hi=1e2, lo_open=True,
                                  doc="shank moment of inertia about its CoM (pitch axis)")
    slider_damping: float = _param(2.0, unit="N s/m", tag="[A]", lo=0.0, hi=1e4,
                                   doc="viscous damping B_z of the vertical slider")
    hip_damping: float = _param(0.05, unit="N m s/rad", tag="[A]", lo=0.0, hi=1e3,
                                doc="viscous damping of the passive hip")
    knee_damping: float = _param(1.0, unit="N m s/rad", tag="[A]", lo=0.0, hi=1e3,
                                 doc="viscous link-side damping B_knee")
    knee_lower_limit: float = _param(0.10, unit="rad", tag="[A]", lo=-math.pi, hi=math.pi,
                                     doc="knee flexion lower limit (near full extension)")
    knee_upper_limit: float = _param(2.60, unit="rad", tag="[A]", lo=-math.pi, hi=math.pi,
                                     doc="knee flexion upper limit: a deep retraction stops here "
                                         "instead of driving the leg through the floor")


# The motor winding's connection (`MotorConfig.winding`).
WINDINGS = ("driven", "shorted", "open")


@dataclass
class MotorConfig:
    """Brushless DC motor M1, Kollmorgen RBE-01810-A (eq. 3)."""

    torque_constant: float = _param(0.0855, unit="N m/A", tag="[P]", lo=0.0, hi=10.0,
                                    lo_open=True, doc="Kt")
    back_emf_constant: float = _param(0.0855, unit="V s/rad", tag="[S]", lo=0.0, hi=10.0,
                                      lo_open=True, doc="K_omega (= Kt in SI)")
    resistance: float = _param(1.22, unit="ohm", tag="[P]", lo=0.0, hi=1e3, lo_open=True,
                               doc="winding resistance R")
    inductance: float = _param(0.9e-3, unit="H", tag="[P]", lo=0.0, hi=1.0, lo_open=True,
                               doc="winding inductance L (L/R = 0.74 ms)")
    winding: str = field(default="driven", metadata=dict(
        unit="-", tag="[A]", lo=None, hi=None, choices=WINDINGS,
        doc="'driven': the controller's voltage; 'shorted': 0 V across the winding (the "
            "back-EMF current brakes the rotor); 'open': no current (i = 0, the series "
            "spring's motor end is a free rotor): the passive legs of the ablation"))


@dataclass
class TransmissionConfig:
    """Harmonic drive and series torsion bar between rotor and knee (eqs. 2, 4)."""

    gear_ratio: float = _param(160.0, unit="-", tag="[A]", lo=1.0, hi=1e4,
                               doc="N, harmonic drive CSD-25-160, a catalogue ratio listed "
                                   "beside this motor [S]; N = 100 makes the in-air knee loop "
                                   "unstable with the paper's gains (docs/parameters.md)")
    rotor_inertia: float = _param(4.72e-5, unit="kg m^2", tag="[P]", lo=0.0, hi=1.0,
                                  lo_open=True, doc="Jm, rotor + gearbox, motor side")
    rotor_damping: float = _param(3.0e-5, unit="N m s/rad", tag="[A]", lo=0.0, hi=1.0,
                                  doc="Bm, motor side")
    stiffness: float = _param(930.0, unit="N m/rad", tag="[P]", lo=0.0, hi=1e6, lo_open=True,
                              doc="Kh, torsion bar (940 measured); 6000 in the rigid case")
    damping: float = _param(5.0, unit="N m s/rad", tag="[A]", lo=0.0, hi=1e4,
                            doc="Dh, torsion bar + harmonic drive damping; with less the in-air "
                                "knee loop is unstable (docs/parameters.md)")


@dataclass
class ControllerConfig:
    """Impedance controller of Fig. 2: outer PD on the knee angle, inner PI on the torque."""

    position_stiffness: float = _param(1000.0, unit="N m/rad", tag="[P]", lo=0.0, hi=1e6,
                                       doc="Kp of the outer PD loop (compliant case)")
    position_damping: float = _param(10.0, unit="N m s/rad", tag="[P]", lo=0.0, hi=1e4,
                                     doc="Kd of the outer PD loop")
    torque_kp: float = _param(1.0, unit="V/(N m)", tag="[P]", lo=0.0, hi=1e3,
                              doc="kp of the inner PI torque loop")
    torque_ki: float = _param(2.5, unit="V/(N m s)", tag="[P]", lo=0.0, hi=1e5,
                              doc="ki of the inner PI torque loop")
    period: float = _param(1e-3, unit="s", tag="[P]", lo=1e-5, hi=0.1,
                           doc="control period (1 kHz), zero-order hold")
    knee_reference: float = _param(math.pi / 2, unit="rad", tag="[P]", lo=-math.pi, hi=math.pi,
                                   doc="knee angle held before and after the reflex (90 deg)")
    voltage_limit: float = _param(40.0, unit="V", tag="[S]/[A]", lo=0.0, hi=1e3, lo_open=True,
                                  doc="motor voltage saturation (36 V, 48 V sensitivity cases)")
    current_limit_enabled: bool = field(default=False, metadata=dict(
        unit="-", tag="[A]", doc="clamp the voltage so that the steady-state current stays "
                                 "within current_limit", lo=None, hi=None))
    current_limit: float = _param(17.9, unit="A", tag="[A]", lo=0.0, hi=1e3, lo_open=True,
                                  doc="peak torque / Kt; used only when current_limit_enabled")
    sensor_delay: float = _param(0.0, unit="s", tag="[A]", lo=0.0, hi=0.05,
                                 doc="measurement delay (whole control periods, <= max_delay)")
    actuation_delay: float = _param(0.0, unit="s", tag="[A]", lo=0.0, hi=0.05,
                                    doc="voltage delay (whole control periods, <= max_delay)")
    max_delay: float = _param(0.0, unit="s", tag="[A]", lo=0.0, hi=0.05,
                              doc="size of the delay buffers (structural; 0 = no buffers)")


@dataclass
class ReflexConfig:
    """The retraction reflex: a pulse through a first-order low-pass (Fig. 6).

    theta_ref(t) = knee_reference + lowpass(theta_r * 1[t1 <= t < t2]); theta_r > 0 is more
    flexion (retraction).  Times are seconds since release; the policy does not know the impact.
    """

    t1: float = _param(0.0, unit="s", tag="[P]", lo=0.0, hi=10.0, doc="pulse start")
    t2: float = _param(0.0, unit="s", tag="[P]", lo=0.0, hi=10.0, doc="pulse end (>= t1)")
    theta_r: float = _param(0.0, unit="rad", tag="[P]", lo=-1.5, hi=1.5,
                            doc="pulse height, > 0 = retraction (0 = no reflex)")
    filter_time_constant: float = _param(0.010, unit="s", tag="[A]", lo=0.0, hi=1.0,
                                         doc="first-order low-pass time constant (0 = none)")
    trigger: str = field(default="time", metadata=dict(
        unit="-", tag="[A]", lo=None, hi=None, choices=("time", "contact", "torque"),
        doc="'time': t1, t2 since release; 'contact' / 'torque': since the impact is detected "
            "by the foot contact sensor / the knee torque sensor"))
    detection_latency: float = _param(0.0, unit="s", tag="[A]", lo=0.0, hi=0.1,
                                      doc="latency of the impact detection")
    contact_force_threshold: float = _param(20.0, unit="N", tag="[A]", lo=0.0, hi=1e4,
                                            lo_open=True, doc="contact sensor fires above this")
    torque_threshold: float = _param(10.0, unit="N m", tag="[A]", lo=0.0, hi=1e4, lo_open=True,
                                     doc="torque sensor fires when |tau_s| exceeds this")


@dataclass
class GroundConfig:
    """The paper's ground: a unilateral linear spring-damper with Coulomb friction."""

    stiffness: float = _param(30e3, unit="N/m", tag="[P]", lo=0.0, hi=1e9, lo_open=True,
                              doc="K")
    damping: float = _param(1e3, unit="N s/m", tag="[P]", lo=0.0, hi=1e7, doc="D")
    friction: float = _param(0.9, unit="-", tag="[P]", lo=0.0, hi=10.0,
                             doc="Coulomb friction mu (static = dynamic)")
    contact_model: str = field(default="point", metadata=dict(
        unit="-", tag="[A]", doc="'point' (SAP Kelvin-Voigt, exact) or 'hydroelastic'",
        choices=("point", "hydroelastic"), lo=None, hi=None))
    hydroelastic_slab_thickness: float = _param(
        0.05, unit="m", tag="[A]", lo=0.0, hi=10.0, lo_open=True,
        doc="thickness of the compliant ground slab in the hydroelastic option")
    hydroelastic_reference_depth: float = _param(
        0.010, unit="m", tag="[A]", lo=0.0, hi=0.02, lo_open=True,
        doc="penetration at which the hydroelastic sphere-on-slab law has secant stiffness K")


@dataclass
class DropSetup:
    """The drop: clearance, horizon, initial posture."""

    drop_height: float = _param(0.2, unit="m", tag="[P]", lo=0.0, hi=5.0,
                                doc="foot clearance at release (lowest point of the foot)")
    horizon: float = _param(0.5, unit="s", tag="[A]", lo=0.0, hi=30.0, lo_open=True,
                            doc="simulated time from release")
    initial_knee_angle: float = _param(math.pi / 2, unit="rad", tag="[P]", lo=-math.pi,
                                       hi=math.pi, doc="knee flexion at release (90 deg)")
    gravity: float = _param(9.81, unit="m/s^2", tag="[P]", lo=0.0, hi=100.0, doc="g")


FIDELITIES = ("accurate", "fast")


@dataclass
class SimulationConfig:
    """Numerics: the fidelity of a trial, the plant's steps and settings, logging.

    Mapped onto Drake's ``MultibodyPlantConfig`` by ``drake_hopleg.diagram.plant_config``
    (discrete SAP, the contact model of ``ground``, unsampled output ports).
    """

    fidelity: str = field(default="accurate", metadata=dict(
        unit="-", tag="[A]", lo=None, hi=None, choices=FIDELITIES,
        doc="'accurate': the plant steps at fine_time_step around each touchdown (peak link "
            "torque within 1 % of dt -> 0); 'fast': time_step throughout (exploration; at "
            "1 ms up to 4 % off near a reflex optimum)"))
    time_step: float = _param(1e-3, unit="s", tag="[A]", lo=1e-6, hi=1e-3,
                              doc="discrete SAP plant step (outside the fine windows); must "
                                  "divide the control period")
    fine_time_step: float = _param(2.5e-4, unit="s", tag="[A]", lo=1e-6, hi=1e-3,
                                   doc="plant step around each touchdown ('accurate'): "
                                       "time_step / 2^n, or >= time_step for none")
    fine_window: float = _param(0.01, unit="s", tag="[A]", lo=0.0, hi=10.0,
                                doc="fine steps until this long after each touchdown "
                                    "('accurate'; they start 3 ms before it)")
    sap_near_rigid_threshold: float = _param(
        1.0, unit="-", tag="[A]", lo=0.0, hi=100.0,
        doc="MultibodyPlantConfig.sap_near_rigid_threshold (Drake's default)")
    log_period: float = _param(1e-3, unit="s", tag="[A]", lo=1e-6, hi=1e-3,
                               doc="time-series sampling (>= 1 kHz)")
    fast_forward_flight: bool = field(default=True, metadata=dict(
        unit="-", tag="[A]", lo=None, hi=None,
        doc="start the simulation shortly before touchdown (or the reflex) from the closed-form "
            "free fall instead of simulating the fall step by step"))
    fast_forward_margin: float = _param(0.010, unit="s", tag="[A]", lo=0.0, hi=1.0,
                                        doc="simulated flight kept before the predicted touchdown")


@dataclass
class SafetyConfig:
    """Thresholds of the safe region (dashed lines of Figs. 8b, 9b) and of the safe envelope."""

    link_torque_limit: float = _param(123.0, unit="N m", tag="[S]", lo=0.0, hi=1e5,
                                      lo_open=True, doc="repeated peak torque of CSD-25-160")
    motor_torque_limit: float = _param(1.53, unit="N m", tag="[S]", lo=0.0, hi=1e3, lo_open=True,
                                       doc="motor peak torque (motor side); N times at the link")


@dataclass
class RewardConfig:
    """The learning reward r = exp(-c tau*)."""

    scale: float = _param(0.001, unit="1/(N m)", tag="[P]", lo=0.0, hi=1.0, lo_open=True,
                          doc="c")


@dataclass
class Scenario:
    """Everything one drop trial needs.  The defaults are the paper's compliant case."""

    leg: LegConfig = field(default_factory=LegConfig)
    motor: MotorConfig = field(default_factory=MotorConfig)
    transmission: TransmissionConfig = field(default_factory=TransmissionConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    reflex: ReflexConfig = field(default_factory=ReflexConfig)
    ground: GroundConfig = field(default_factory=GroundConfig)
    drop: DropSetup = field(default_factory=DropSetup)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    seed: int = field(default=0, metadata=dict(unit="-", tag="[A]", lo=0, hi=2**32 - 1,
                                               doc="seed of everything random in a study"))


def _iter_fields(obj: Any, prefix: str = ""):
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            yield from _iter_fields(value, name + ".")
        else:
            yield name, f, value


def _range_text(meta: dict) -> str:
    lo, hi = meta.get("lo"), meta.get("hi")
    left = "(" if meta.get("lo_open") else "["
    right = ")" if meta.get("hi_open") else "]"
    return f"{left}{lo}, {hi}{right}"


def validate(config: Scenario) -> Scenario:
    """Checks every field's type and range and the cross-field rules; returns `config`.

    Raises:
        ConfigError: naming the dotted field, its value and the allowed range.
    """
    for name, f, value in _iter_fields(config):
        meta = f.metadata
        if f.type in ("bool", bool):
            if not isinstance(value, bool):
                raise ConfigError(f"{name}: expected true/false, got {value!r}")
            continue
        if f.type in ("str", str):
            if not isinstance(value, str):
                raise ConfigError(f"{name}: expected a string, got {value!r}")
            choices = meta.get("choices")
            if choices and value not in choices:
                raise ConfigError(f"{name}: {value!r} is not one of {', '.join(choices)}")
            continue
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{name}: expected a number, got {value!r}")
        if f.type in ("int", int) and not isinstance(value, int):
            raise ConfigError(f"{name}: expected an integer, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{name}: must be a finite number in {_range_text(meta)} "
                              f"{meta.get('unit', '')}, got {value!r}")
        lo, hi = meta.get("lo"), meta.get("hi")
        too_low = lo is not None and (value <= lo if meta.get("lo_open") else value < lo)
        too_high = hi is not None and (value >= hi if meta.get("hi_open") else value > hi)
        if too_low or too_high:
            raise ConfigError(f"{name} = {value!r} is out of range; allowed {_range_text(meta)} "
                              f"{meta.get('unit', '')}".rstrip())
    reflex = config.reflex
    if reflex.t2 < reflex.t1:
        raise ConfigError(f"reflex.t2 = {reflex.t2} must be >= reflex.t1 = {reflex.t1} "
                          "(a pulse ends after it starts)")
    leg = config.leg
    if leg.knee_lower_limit >= leg.knee_upper_limit:
        raise ConfigError("leg.knee_lower_limit must be < leg.knee_upper_limit")
    if not leg.knee_lower_limit < config.drop.initial_knee_angle < leg.knee_upper_limit:
        raise ConfigError(f"drop.initial_knee_angle must lie inside the knee limits "
                          f"({leg.knee_lower_limit}, {leg.knee_upper_limit}) rad")
    if leg.thigh_com > leg.thigh_length or leg.shank_com > leg.shank_length:
        raise ConfigError("leg.thigh_com / leg.shank_com must lie on the link "
                          "(0 <= com <= length)")
    sim, ctrl = config.simulation, config.controller
    for name in ("sensor_delay", "actuation_delay"):
        value = getattr(ctrl, name)
        if value > ctrl.max_delay + 1e-12:
            raise ConfigError(f"controller.{name} = {value} s exceeds controller.max_delay = "
                              f"{ctrl.max_delay} s (set max_delay to the largest delay studied)")
        samples = value / ctrl.period
        if abs(samples - round(samples)) > 1e-6:
            raise ConfigError(f"controller.{name} = {value} s must be a whole number of "
                              f"control periods ({ctrl.period} s)")
    ratio = ctrl.period / sim.time_step
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ConfigError(f"simulation.time_step = {sim.time_step} s must divide "
                          f"controller.period = {ctrl.period} s (so voltage steps line up)")
    steps = sim.time_step / sim.fine_time_step
    if steps > 1.0 + 1e-9 and (abs(steps - round(steps)) > 1e-9 * steps
                               or round(steps) & (round(steps) - 1)):
        raise ConfigError(f"simulation.fine_time_step = {sim.fine_time_step} s must be "
                          f"simulation.time_step = {sim.time_step} s divided by a power of two "
                          "(1/2, 1/4, ...: exact clocks), or >= time_step (no fine steps)")
    if config.ground.contact_model == "hydroelastic" and (
            config.ground.hydroelastic_reference_depth >= leg.foot_radius):
        raise ConfigError("ground.hydroelastic_reference_depth must be < leg.foot_radius")
    return config


def _check_keys(schema: type, data: Any, prefix: str = "") -> None:
    """Raises ConfigError naming the dotted field for a key that `schema` (a dataclass type)
    does not have, or a value of the wrong kind (yaml_load_typed's own messages do not name it).
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(schema)
    for key, value in data.items():
        if key not in hints:
            allowed = ", ".join(hints)
            raise ConfigError(f"{prefix}{key}: unknown configuration key; allowed here: {allowed}")
        sub = hints[key]
        name = f"{prefix}{key}"
        if dataclasses.is_dataclass(sub):
            _check_keys(sub, value, name + ".")
        elif sub is bool:
            expect_bool(value, name)
        elif sub is int:
            expect_integer(value, name)
        elif sub is float:
            expect_number(value, name)  # not a bool; numeric text (YAML 1.1's 1e6) is one
        elif sub is str and not isinstance(value, str):
            raise ConfigError(f"{name}: expected a string, got {value!r}")


def _merge_yaml(text: str, base: Scenario, *, source: str, child_name: str | None = None,
                check: bool = True) -> Scenario:
    """`base` with the fields of a YAML text (or of its `child_name` entry) loaded over it by
    `yaml_load_typed`; key and type errors name the dotted field.  Validated when `check`."""
    # The one bounded loader (sizes, depth, aliases, duplicate keys); yaml_load_typed reads the
    # text again only once it is known to be small.
    document = load_yaml(text, source=source)
    if isinstance(document, dict):  # root keys "_..." are anchors and templates (as in Drake)
        document = {k: v for k, v in document.items()
                    if not (isinstance(k, str) and k.startswith("_"))}
    if document is None:
        document, text = {}, "{}"
    if child_name is not None:
        if not isinstance(document, dict) or child_name not in document:
            names = ", ".join(document) if isinstance(document, dict) else ""
            raise ConfigError(f"{source}: no scenario named {child_name!r}; allowed: {names}")
        document = document[child_name] or {}
    _check_keys(Scenario, document)
    try:
        merged = yaml_load_typed(schema=Scenario, data=text, child_name=child_name,
                                 defaults=copy.deepcopy(base)) if document else copy.deepcopy(base)
    except (RuntimeError, ValueError, TypeError, AssertionError) as err:
        raise ConfigError(f"{source}: {err}") from err
    return validate(merged) if check else merged


SCENARIOS_FILE = Path(__file__).resolve().parent / "scenarios.yaml"


def scenario_names() -> tuple[str, ...]:
    """Every named scenario of the shipped ``scenarios.yaml`` (the paper's cases and the soft
    pad of its experiment)."""
    return tuple(load_yaml(SCENARIOS_FILE.read_text(encoding="utf-8"), source="scenario"))


# The paper's two cases (Sec. V A, B); the other entries (e.g. "compliant_soft_pad") vary them.
# The paper's two cases (Sec. V A, B): the studies compare them; every entry can be loaded.
CASES = tuple(name for name in scenario_names() if name in ("compliant", "rigid"))


def load_scenario(name: str = "compliant", *, filename: str | Path | None = None,
                  text: str | None = None, overrides: Sequence[str] = ()) -> Scenario:
    """The one scenario loader, in the manner of Drake's ``examples/hardware_sim``.

    1. the entry `name` of `filename` (default: the shipped ``scenarios.yaml``, whose entries
       are the paper's two cases, Sec. V A and B) over the defaults of `Scenario`;
    2. then a YAML `text` over that (e.g. a ``--config`` file's text);
    3. then dotted ``FIELD=VALUE`` `overrides` (``--set transmission.stiffness=2000``);
    validated once at the end.

    Raises:
        ConfigError: an unknown scenario, key or field, a value of the wrong type or out of
            range, naming the dotted field and the allowed range.
    """
    path = Path(filename) if filename is not None else SCENARIOS_FILE
    file_text = read_yaml_text(path, source="scenario")
    source = "scenario" if filename is None else str(path)
    scenario = _merge_yaml(file_text, Scenario(), source=source, child_name=name, check=False)
    if text is not None:
        scenario = _merge_yaml(text, scenario, source="config", check=False)
    for assignment in overrides:
        scenario = apply_override(scenario, assignment, check=False)
    return validate(scenario)


def apply_override(config: Scenario, assignment: str, *, check: bool = True) -> Scenario:
    """A copy of `config` with one dotted field set from text: ``"transmission.stiffness=2000"``.

    The value is read as YAML, exactly as in a config file.

    Raises:
        ConfigError: malformed text, an unknown field, or a value of the wrong type.
    """
    name, sep, value_text = assignment.partition("=")
    name, value_text = name.strip(), value_text.strip()
    if not sep or not name or not value_text:
        raise ConfigError(f"--set {assignment!r}: expected FIELD=VALUE, e.g. "
                          "transmission.stiffness=2000")
    parts = name.split(".")
    text = value_text
    for part in reversed(parts):
        text = f"{{{part}: {text}}}"
    return _merge_yaml(text, config, source=f"--set {name}", check=check)


def config_from_yaml_text(text: str, *, base: Scenario | None = None) -> Scenario:
    """Parses YAML text over `base` (default: the compliant case) and validates it."""
    return _merge_yaml(text, base if base is not None else Scenario(), source="config")


def read_config_text(path: str | Path) -> str:
    """The text of a YAML config file; ConfigError when it cannot be read as text."""
    return read_yaml_text(path, source="config")


def load_config(path: str | Path, *, base: Scenario | None = None) -> Scenario:
    """Loads a YAML config file over `base` (a named case, or the defaults)."""
    return config_from_yaml_text(read_config_text(path), base=base)


def config_to_yaml(config: Scenario) -> str:
    """The YAML text of `config` (every field, so a saved config reproduces the run)."""
    return yaml_dump_typed(config)


def save_config(config: Scenario, path: str | Path) -> None:
    """Writes `config` as YAML, atomically."""
    atomic_write_text(path, config_to_yaml(config))


def parameter_table(config: Scenario | None = None) -> list[dict[str, Any]]:
    """Rows of every parameter, for reports: name (dotted), value, unit, tag, note, the field's
    metadata (``meta``: range, choices) and its group's docstring summary (``group_doc``)."""
    config = config if config is not None else Scenario()
    groups = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            groups[f.name] = (type(value).__doc__ or "").strip().splitlines()[0]
    rows = []
    for name, f, value in _iter_fields(config):
        meta = f.metadata
        group = name.split(".")[0] if "." in name else ""
        rows.append(dict(name=name, value=value, unit=meta.get("unit", ""),
                         tag=meta.get("tag", ""), note=meta.get("doc", ""), meta=dict(meta),
                         group_doc=groups.get(group, "")))
    return rows


def case_overrides(assignments: Sequence[str]) -> dict[str, list[str]]:
    """Splits ``CASE.field=value`` (or ``all.field=value``) assignments by case."""
    out: dict[str, list[str]] = {case: [] for case in CASES}
    for assignment in assignments:
        case, _, rest = assignment.partition(".")
        if case == "all":
            for values in out.values():
                values.append(rest)
        elif case in out:
            out[case].append(rest)
        else:
            raise ConfigError(f"--set {assignment!r}: must start with one of "
                              f"{', '.join(CASES)} or all")
    return out
