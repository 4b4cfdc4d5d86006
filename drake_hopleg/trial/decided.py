"""When a drop's outcome is decided: the certificate that lets a trial stop before its horizon.

A trial's outcome -- tau* (the peak |link torque|), the reward, the safety verdict (the peaks of
|tau| and |i| against their limits) and the failure flags -- is decided at a time t_s when no
sample after t_s can raise any of those peaks or set any flag.  Why an energy bound alone cannot
show that: the drive can put V_max^2 / (4 R) = 328 W into the leg (40 V, 1.22 ohm) and holds
N K_t i_max = 245 N m at the link at its current limit, so an energy budget that includes "what
the drive can still inject" over a 0.25 s remainder is 80 J, an order of magnitude above the
few joules that raise |tau| past tau* (tau*^2 / (2 K_h) = 5 J), and the winding stores only
L i^2 / 2 = 0.1-0.4 J at the peak current (17.9-29 A).  Only the controller keeps the drive
from doing so; the certificate therefore bounds the closed loop -- leg, ground, series spring,
motor and controller together -- and not an open-loop energy.

The bound.  Once the reflex pulse has ended, the leg is in contact and the drive is inside its
limits, the drop is the discrete closed loop x_{k+1} = F(x_k, r_k) sampled at the control period
P, with x the diagram's whole discrete state (leg, rotor, current, PI integral, delay buffers),
r_k the reflex's low-pass residual r(t_k) = r(t_2) exp(-(t_k - t_0 - t_2)/T) (known in closed
form) and y_k = g(x_k) every logged channel (the logger samples at P).  F and g are smooth while
no limit or contact switch is active (no voltage or current clamp, foot sticking with positive
normal force, knee off its limits), and their Jacobians A = dF/dx, B = dF/dr, C = dg/dx at the
state x_s are taken by finite differences of one period of the same diagram (`_Probe`: a
second Simulator, one probe per state entry, run one after another).  The
linear prediction

    e_0 = 0,   e_{k+1} = (F(x_s, r_s) - x_s) + A e_k + B (r_k - r_s),   y_k = g(x_s) + C e_k

is then computed for every sample to the horizon (a few hundred products of a ~16 x 16 matrix),
and the trial stops when every predicted sample keeps a margin STOP_MARGIN to what would change
the outcome:

- |tau_k| <= (1 - STOP_MARGIN) tau*(t_s)  and  |i_k| <= (1 - STOP_MARGIN) max |i|(t_s): no later
  peak of the link torque, the motor torque (N K_t i) or the current, so the safety verdict and
  tau* keep their values and their times;
- |v_k| <= (1 - STOP_MARGIN) V_max and, with the current clamp, |v_k - K_w omega_k| <=
  (1 - STOP_MARGIN) R i_max: the voltage reaches neither limit (no saturated sample, no limit
  reversal) and F stays smooth;
- F_z,k >= MIN_NORMAL_FORCE x the leg's weight, |F_x,k| <= (1 - STOP_MARGIN) mu F_z,k and the
  foot's clearance <= 0: the foot stays on the ground and sticks (no later touchdown, which the
  accurate fidelity would refine);
- penetration <= (1 - STOP_MARGIN) MAX_GROUND_COMPRESSION, the knee at least KNEE_MARGIN inside
  its limits, base and knee above the ground: no failure flag;
- the drive's stored energy <= (1 - STOP_MARGIN) of its peak so far: `peak_stored_energy` keeps
  its value (and with it the divergence flag).

Soundness.  For the linearized closed loop the prediction is exact, so the checks are a proof.
The nonlinear remainder of F (the leg's kinematics and mass matrix, the contact law) is second
order in the distance the state still travels from x_s, which is small where the certificate
passes (a leg settling in contact, every predicted sample inside the margins); STOP_MARGIN = 20 %
of every peak and limit is the allowance for it.  This is the part that is not a proof: the
evidence is the verification sets of studies/bench_early_stop.py (the four reference landings,
200 random reflexes per leg, the envelope's points, both fidelities), on which tau*, the reward,
the safety verdict and the failure flags of every stopped trial equal those of the full run
(tests/test_early_stop.py runs a subset).  A certificate that fails waits RETRY_AFTER before the
next try; a trial gets MAX_TRIES.

Measured (studies/bench_early_stop.py, 488 trials per fidelity, A/B interleaved on a heavily
loaded 2-core machine): all identical at both fidelities (none of them failed, 473 unsafe);
23-24 % of them stop, on average 81-84 ms before the horizon (20-250 ms); the wall time per
trial is 19 % (fast) and 7 % (accurate) longer, not shorter.  The landings are rarely decided
early: the reference landings bounce (compliant: off the ground at 0.33 s, back at 0.44 s) or
saturate the voltage when the knee extends after the reflex (0.40-0.45 s), and many random
reflexes end near or after the 0.5 s horizon; and a try costs about a dozen simulated periods
(one per state entry, through the Python blocks).  Hence stop="horizon" stays the default.

Metrics that need the horizon.  The settling check (`settle_rms_knee_velocity`) is computed only
when the run is long enough (`trial.metrics.SETTLE_WINDOW`): the certificate is never tried
when it applies, so those runs go to their horizon.  The energy budget and the current bound of
`PhysicsCheck` are those of the whole horizon, and `voltage_saturation_fraction` counts the
horizon's samples (the unsimulated ones are certified unsaturated), so both keep their values.
What a stopped trial does not have: the series after t_s, and the metrics that would read it
(min/max knee angle, foot slip, peak GRF after t_s; the certificate bounds their outcome-relevant
parts only).  `DropResult.stopped_at` says when a trial stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import InitializeParams, Simulator

from drake_hopleg.diagram import log_slices
from drake_hopleg.model.ground import MAX_GROUND_COMPRESSION
from drake_hopleg.model.kinematics import BASE_BOX_SIZE, KNEE_SPHERE_RADIUS, FootKinematics
from drake_hopleg.scenario import Scenario
from drake_hopleg.systems.controller import ControllerState
from drake_hopleg.systems.reflex import filtered_pulse
from drake_hopleg.trial.metrics import SETTLE_WINDOW, TRANSIENT_SETTLE_TIME, drive_stored_energy

# The margin every predicted sample keeps to a peak so far or a limit [-].
STOP_MARGIN = 0.2
# The predicted normal force stays above this fraction of the leg's weight [-].
MIN_NORMAL_FORCE = 0.3
# The knee stays this far inside its joint limits [rad] (metrics: 1 mrad counts as at a limit).
KNEE_MARGIN = 0.05
# The certificate is tried at most this many times per trial, and only when at least
# MIN_REMAINDER [s] of the horizon is left (each try costs ~ one period per state entry).
MAX_TRIES = 3
MIN_REMAINDER = 0.02
# After a try that fails, the next one waits this long [s] (a prediction that fails sees a
# bounce or a saturation coming, which takes longer than a checkpoint period to pass).
RETRY_AFTER = 0.05
# Finite-difference step, relative to max(1, |x_j|) [-].
FD_STEP = 1e-5

STOP_RULES = ("horizon", "decided")

_NO_INITIALIZATION_EVENTS = InitializeParams(suppress_initialization_events=True)


@dataclass(frozen=True)
class Decision:
    """The certificate at one time: `decided` or the first check that failed (`reason`)."""

    time: float
    decided: bool
    reason: str = ""
    predicted_peak_torque: float = math.nan  # max predicted |tau| after the time [N m]


def settle_check_applies(config: Scenario, excitations: list[float]) -> bool:
    """True when `PhysicsCheck` will judge the knee's settling over the horizon's last
    SETTLE_WINDOW (then the trial must run to its horizon)."""
    last = max(excitations) if excitations else 0.0
    return config.drop.horizon - SETTLE_WINDOW >= last + TRANSIENT_SETTLE_TIME


def reflex_ended_at(config: Scenario, detection_time: float) -> float | None:
    """The time the reflex pulse ends [s]; 0 for no pulse; None while a detected trigger has
    not fired (the pulse is still to come)."""
    reflex = config.reflex
    if reflex.theta_r == 0.0 or reflex.t2 <= reflex.t1:
        return 0.0
    t0 = 0.0 if reflex.trigger == "time" else detection_time
    if t0 < 0.0:
        return None
    return t0 + reflex.t2


def early_stop_allowed(config: Scenario, t: float, detection_time: float,
                       certificate: OutcomeCertificate) -> bool:
    """The cheap preconditions of the certificate at time t [s] of a landed trial: the reflex
    pulse has ended, the settling check does not apply, the logger samples every control
    period, enough of the horizon is left and the tries are not used up."""
    sim, period = config.simulation, config.controller.period
    horizon = config.drop.horizon
    ended = reflex_ended_at(config, detection_time)
    if certificate.tries >= MAX_TRIES or t < certificate.next_try - 1e-12:
        return False
    if ended is None or t < ended - 1e-12:
        return False
    if abs(sim.log_period - period) > 1e-12 * period or horizon - t < MIN_REMAINDER:
        return False
    # The settling check's last excitation is at least the pulse's end (and the impact, >= 0):
    # taking the impact as 0 decides "applies" whenever it might.
    return not settle_check_applies(config, [ended])


def outcome_peaks(data: np.ndarray, config: Scenario) -> dict[str, float]:
    """The peaks so far of the logged `data` (channels x samples) that the outcome reads:
    |link torque|, |current| and the drive's stored energy (`PhysicsCheck`)."""
    s = log_slices()
    current = data[s["current"]][0]
    stored = drive_stored_energy(config, data[s["motor_state"].start + 1],
                                 data[s["deflection_torque"]][0], current)
    return {"link_torque": float(np.max(np.abs(data[s["link_torque"]][0]))),
            "current": float(np.max(np.abs(current))), "stored_energy": float(np.max(stored))}


class _Probe:
    """A second Simulator on a built drop diagram, for one-period runs from given states."""

    def __init__(self, stage):
        self.diagram, self.handles = stage.diagram, stage.handles
        self.context = self.diagram.CreateDefaultContext()
        self.simulator = Simulator(self.diagram, self.context)
        self._logger_context = self.handles.logger.GetMyContextFromRoot(self.context)
        controller = self.handles.controller
        self._controller_context = controller.GetMyMutableContextFromRoot(self.context)
        self._params = self._controller_context.get_mutable_numeric_parameter(
            controller.params_index())

        dv = self.context.get_discrete_state()
        self._groups = [dv.get_vector(g).size() for g in range(dv.num_groups())]
        self.dynamic = self._dynamic_entries()

    def _dynamic_entries(self) -> np.ndarray:
        """Indices of the flat state that F depends on: all but what the controller and the
        reflex only record (their sample's outputs, overwritten at the next sample, and the
        constant detection time)."""
        n = sum(self._groups)
        self.set_state(np.arange(n, dtype=float))
        records = set()
        controller = self.handles.controller.GetMyContextFromRoot(self.context)
        held = controller.get_discrete_state(0).value()
        records.update(int(i) for i in held[1:])  # all but the torque integral
        # The held voltage v_k: computed at each sample, logged as controller_state.voltage.
        self.voltage_entry = int(held[ControllerState._fields.index("voltage")])
        records.update(int(i) for i in controller.get_discrete_state(1).value())  # voltage
        reflex = self.handles.reflex.GetMyContextFromRoot(self.context)
        records.update(int(i) for i in reflex.get_discrete_state(0).value())
        return np.array([i for i in range(n) if i not in records])

    def load(self, source, *, parameters: bool) -> None:
        """Takes the time and state of the root Context `source`, and its parameters when
        `parameters` (they are a trial's: once per trial)."""
        if parameters:
            self.context.SetTimeStateAndParametersFrom(source)
        else:
            self.context.SetTime(source.get_time())
            self.context.get_mutable_discrete_state().SetFrom(source.get_discrete_state())
        self.simulator.Initialize(_NO_INITIALIZATION_EVENTS)

    def state(self) -> np.ndarray:
        dv = self.context.get_discrete_state()
        return np.concatenate([dv.get_vector(g).value() for g in range(dv.num_groups())])

    def set_state(self, x: np.ndarray) -> None:
        dv = self.context.get_mutable_discrete_state()
        start = 0
        for g, size in enumerate(self._groups):
            dv.get_mutable_vector(g).SetFromVector(x[start:start + size])
            start += size

    def outputs(self) -> np.ndarray:
        """Every logged channel at the Context's state (what the logger would record)."""
        return self.handles.logger.get_input_port().Eval(self._logger_context).copy()

    def step(self, x: np.ndarray, period: float, knee_reference: float):
        """(g(x), F(x)) from the probe's time t (then t + period) with the controller's
        knee_reference set.  F does not depend on t but through the reflex offset r(t), which
        the caller compensates in knee_reference (the controller reads knee_reference + r(t)),
        so the probes run one after another without going back in time."""
        self.set_state(x)
        params = self._params.value().copy()
        params[4] = knee_reference
        self._params.SetFromVector(params)
        y = self.outputs()
        self.handles.logger.FindMutableLog(self.context).Clear()
        self.simulator.AdvanceTo(self.context.get_time() + period)
        return y, self.state()


def source_params(source, controller) -> np.ndarray:
    """The controller's numeric parameters in the root Context `source`."""
    return controller.GetMyContextFromRoot(source).get_numeric_parameter(
        controller.params_index()).value().copy()


class OutcomeCertificate:
    """Tries the certificate (module doc) on the coarse stage of a trial."""

    def __init__(self, stage, config: Scenario):
        self._probe = _Probe(stage)
        self.tries = 0
        self.next_try = -math.inf  # no try before this time [s]
        self.last: Decision | None = None  # the last try's decision

    def check(self, source, config: Scenario, peaks: dict[str, float],
              detection_time: float) -> Decision:
        """Whether the trial whose root Context is `source` (at a control sample) is decided,
        given the `peaks` of its samples so far: "link_torque", "current", "stored_energy"."""
        self.tries += 1
        t = source.get_time()
        self.next_try = t + RETRY_AFTER
        controller = config.controller
        period = controller.period
        horizon = config.drop.horizon
        steps = int(math.floor((horizon - t) / period + 1e-9))
        probe = self._probe
        probe.load(source, parameters=self.tries == 1)
        x_s = probe.state()
        if not np.all(np.isfinite(x_s)):
            return Decision(t, False, "state not finite")
        reflex = config.reflex
        t0 = 0.0 if reflex.trigger == "time" else detection_time
        # r(t_k) at the samples t_k = t + k P (the detected trigger fired: the pulse ended).
        dynamic = probe.dynamic
        offsets = filtered_pulse(t + period * np.arange(steps + dynamic.size + 2) - t0,
                                 reflex.t1, reflex.t2, reflex.theta_r,
                                 reflex.filter_time_constant)
        base_reference = controller.knee_reference
        r_s = float(offsets[0])
        # Probe k runs at t + k P: knee_reference - (r_k - r_s) gives it the reference of t.
        y0, x1 = probe.step(x_s, period, base_reference)
        n, m = x_s.size, y0.size
        A, C = np.zeros((n, n)), np.zeros((m, n))
        for k, j in enumerate(dynamic, start=1):
            h = FD_STEP * max(1.0, abs(x_s[j]))
            x = x_s.copy()
            x[j] += h
            y, xn = probe.step(x, period, base_reference - (offsets[k] - r_s))
            A[:, j] = (xn - x1) / h
            C[:, j] = (y - y0) / h
        h = FD_STEP
        k = dynamic.size + 1
        _, xn = probe.step(x_s, period, base_reference - (offsets[k] - r_s) + h)
        B = (xn - x1) / h
        # The controller reads knee_reference + r(t_k): the sample at t_k enters F through r_k.
        # Time-keeping entries (the controller's sample time) advance by P in every probe.
        drift = x1 - x_s
        e = np.zeros(n)
        ys = np.empty((steps, m))
        voltage = log_slices()["controller_state"].start + ControllerState._fields.index("voltage")
        with np.errstate(over="ignore", invalid="ignore"):  # an unstable A: judge says so
            for k in range(steps):
                e = drift + A @ e + B * (offsets[k] - r_s)
                ys[k] = y0 + C @ e
                ys[k, voltage] = x_s[probe.voltage_entry] + e[probe.voltage_entry]
        probe._params.SetFromVector(  # the probes' knee_reference back to the trial's
            source_params(source, self._probe.handles.controller))
        self.last = judge(t, ys, config, peaks)
        return self.last


def judge(t: float, ys: np.ndarray, config: Scenario, peaks: dict[str, float]) -> Decision:
    """The checks of the module doc on the samples `ys` (samples x logged channels), predicted
    or logged, against the `peaks` so far (`outcome_peaks`)."""
    s, keep = log_slices(), 1.0 - STOP_MARGIN
    leg, motor, controller = config.leg, config.motor, config.controller
    ground = config.ground
    if not np.all(np.isfinite(ys)):
        return Decision(t, False, "prediction not finite")
    tau = np.abs(ys[:, s["link_torque"]][:, 0])
    predicted = float(np.max(tau)) if tau.size else 0.0
    z, q_hip, q_knee = (ys[:, s["plant_state"].start + i] for i in range(3))
    current = ys[:, s["current"]][:, 0]
    omega_m = ys[:, s["motor_state"].start + 1]
    voltage = ys[:, s["controller_state"].start + ControllerState._fields.index("voltage")]
    f_x, f_z = ys[:, s["ground_reaction_force"].start], ys[:, s["ground_reaction_force"]
                                                           .start + 1]
    tau_s = ys[:, s["deflection_torque"]][:, 0]
    weight = (leg.base_mass + leg.thigh_mass + leg.shank_mass) * config.drop.gravity
    kinematics = FootKinematics(leg.thigh_length, leg.shank_length)
    clearance = z + kinematics.foot_offset(q_hip, q_knee)[1] - leg.foot_radius
    stored = drive_stored_energy(config, omega_m, tau_s, current)
    knee_height = z - leg.thigh_length * np.cos(q_hip)
    checks = (
        (predicted <= keep * peaks["link_torque"], "link torque near its peak"),
        (np.max(np.abs(current)) <= keep * peaks["current"], "current near its peak"),
        (np.max(np.abs(voltage)) <= keep * controller.voltage_limit, "voltage near its limit"),
        (not controller.current_limit_enabled or np.max(np.abs(
            voltage - motor.back_emf_constant * omega_m))
         <= keep * motor.resistance * controller.current_limit, "current clamp near"),
        (np.min(f_z) >= MIN_NORMAL_FORCE * weight, "normal force low"),
        (np.all(np.abs(f_x) <= keep * ground.friction * f_z), "friction near the cone"),
        (np.max(clearance) <= 0.0, "foot may lift off"),
        (-np.min(clearance) <= keep * MAX_GROUND_COMPRESSION, "penetration"),
        (np.min(q_knee) >= leg.knee_lower_limit + KNEE_MARGIN
         and np.max(q_knee) <= leg.knee_upper_limit - KNEE_MARGIN, "knee near a limit"),
        (np.min(z) >= 0.5 * BASE_BOX_SIZE[2] + 0.01
         and np.min(knee_height) >= KNEE_SPHERE_RADIUS + 0.01, "base or knee near the ground"),
        (np.max(stored) <= keep * peaks["stored_energy"], "stored energy near its peak"),
    )
    for ok, reason in checks:
        if not ok:
            return Decision(t, False, reason, predicted)
    return Decision(t, True, "", predicted)
