"""One drop trial: set the trial's numbers in reused diagrams, simulate, measure.

`simulate_drop(config, reflex)` is the whole API; it keeps one `DropSimulator` per process and per
structural configuration (`diagram.structural_key`), so a study or a learning worker builds the
diagrams once and then only resets the Context and sets numeric parameters for every trial.

A trial has a fidelity, `config.simulation.fidelity` (`FIDELITIES`); `with_fidelity` gives a
copy at another one, and every result names its own (`DropResult.fidelity`, `DropMetrics.fidelity`,
`DropResult.stages`):

- "fast": the plant steps at simulation.time_step (1 ms) throughout, for exploration (at 1 ms
  the peak link torque tau* is up to 4 % off near a reflex optimum: it depends on where the
  touchdown falls within a step);
- "accurate" (the default): the same diagram, and a second one whose plant steps at
  simulation.fine_time_step (1/4 ms; its ratio to time_step is a power of two, so the clocks
  stay exact), the state handed over between the two at control samples.  The trial runs
  coarse a control period at a time while the foot is in the air, switches to fine steps when
  the foot, extrapolated FINE_LEAD ahead, would reach the ground (or from the start when a timed
  reflex moves the knee in the air), stays fine until fine_window after the detected touchdown
  and on while the link torque is near its peak, then coarse to the horizon.  A peak tau* that
  still falls at the coarse step, or a bounce whose torque comes near it, is simulated again with
  fine steps before it (`MAX_FINE_WINDOWS`), from the first pass's last checkpoint before that
  window (`trial.stages.TrialPass`: the same trial, a fraction of the cost).  Measured: within
  0.4 % of a 1e-4 s run on the four reference landings of `hopleg bench`, within 1 % on random
  reflexes.

Both start from the closed-form fall (`trial.flight`) shortly before touchdown when
simulation.fast_forward_flight is set (the default).  It reproduces the simulated fall: exactly
without slider drag, and to 0.05 % of the impact time and 0.3 % of tau* with it (the drag makes
the passive hip swing by about 5 mrad in the falling frame, which the closed form leaves out;
tests/test_fidelity.py).
"""

from __future__ import annotations

import collections
import copy
import math
import threading
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_hopleg.diagram import log_slices, make_drop_diagram, structural_key
from drake_hopleg.model.kinematics import FootKinematics, initial_hip_angle
from drake_hopleg.model.plant_parameters import set_plant_parameters
from drake_hopleg.scenario import FIDELITIES, ReflexConfig, Scenario, validate
from drake_hopleg.systems.controller import ControllerState, controller_params_vector
from drake_hopleg.systems.motor import motor_params_vector
from drake_hopleg.systems.reflex import reflex_params_vector, reflex_pulse
from drake_hopleg.trial.flight import flight_start_time, predicted_touchdown_time, slider_fall
from drake_hopleg.trial.metrics import DropResult, DropTimeSeries, compute_metrics
from drake_hopleg.trial.stages import FINE_LEAD, Checkpoint, LandingWatch, Stage, TrialPass

__all__ = ["FIDELITIES", "FINE_LEAD", "DropSimulator", "Stage", "get_simulator", "simulate_drop",
           "with_fidelity"]

# At most this many fine windows per trial (the first touchdown and two bounces).
MAX_FINE_WINDOWS = 3
# A touchdown counts as a new impact after the foot rose this high above the ground [m].
LIFTOFF_CLEARANCE = 1e-3
# ... and gets fine steps when its torque comes this close (relative) to the trial's peak.
PEAK_MARGIN = 0.1
# After fine_window the fine steps go on while |link torque| >= NEAR_PEAK x its peak so far,
# for at most MAX_FINE_EXTENSION [s] after the touchdown.
NEAR_PEAK = 0.9
MAX_FINE_EXTENSION = 0.1
# A peak link torque that still falls at the coarse step is simulated again with fine steps
# from PEAK_LEAD before it [s].
PEAK_LEAD = 0.015
# After the landing the coarse stage keeps a checkpoint this often [s]: a trial simulated again
# with a later fine window continues from the last one before it.
CHECKPOINT_PERIOD = 0.01


def _on_period(t: float, period: float, rounding) -> float:
    return rounding(t / period - 1e-9 if rounding is math.ceil else t / period + 1e-9) * period


def fine_steps_apply(config: Scenario) -> bool:
    """True when `config` is an "accurate" trial whose fine step is finer than its time step."""
    sim = config.simulation
    return sim.fidelity == "accurate" and sim.fine_time_step < sim.time_step * (1 - 1e-9)


def fine_time_step(config: Scenario) -> float:
    """simulation.time_step / 2^n, the exact fine step of `config` [s]."""
    sim = config.simulation
    return sim.time_step / round(sim.time_step / sim.fine_time_step)


def with_fidelity(config: Scenario, fidelity: str) -> Scenario:
    """A validated copy of `config` simulated at `fidelity` (one of FIDELITIES), e.g. to explore
    at "fast" and re-check the best candidates at "accurate" on the same built diagrams."""
    config = copy.deepcopy(config)
    config.simulation.fidelity = fidelity
    return validate(config)


def _with_reflex(config: Scenario, reflex) -> Scenario:
    if reflex is None:
        return config
    config = copy.deepcopy(config)
    if isinstance(reflex, ReflexConfig):
        config.reflex = copy.deepcopy(reflex)
    else:  # a landing.reflex.Reflex, or (t1, t2, theta_r)
        values = reflex.as_tuple() if hasattr(reflex, "as_tuple") else reflex
        t1, t2, theta_r = (float(x) for x in values)
        config.reflex.t1, config.reflex.t2, config.reflex.theta_r = t1, t2, theta_r
    return config


class _StageDiagram:
    """A built drop diagram at one plant step and its Simulator."""

    def __init__(self, config: Scenario, time_step: float):
        self.diagram, self.handles = make_drop_diagram(config, time_step=time_step)
        self.simulator = Simulator(self.diagram)

    def set_parameters(self, config: Scenario) -> None:
        _set_parameters(self.handles, self.simulator.get_mutable_context(), config)

    def take_over(self, other: _StageDiagram) -> None:
        """Continues from `other`'s time and state (the same layout), with an empty log."""
        source = other.simulator.get_context()
        context = self.simulator.get_mutable_context()
        context.SetTime(source.get_time())
        context.get_mutable_discrete_state().SetFrom(source.get_discrete_state())
        self.handles.logger.FindMutableLog(context).Clear()

    def log(self) -> tuple[np.ndarray, np.ndarray]:
        log = self.handles.logger.FindLog(self.simulator.get_context())
        return log.sample_times().copy(), log.data().copy()


def _set_parameters(h, context, config: Scenario) -> None:
    """Sets the numeric parameters of the blocks with handles `h` in the root `context`."""
    h.reflex.set_parameter_vector(context, reflex_params_vector(config.reflex))
    h.controller.set_parameter_vector(context, controller_params_vector(config.controller,
                                                                        config.motor))
    h.motor.set_parameter_vector(context, motor_params_vector(config.motor))
    h.transmission.set_parameters(context, config.transmission)
    h.motor_torque.set_parameters(context, config.motor)
    h.transmission_torques.set_parameters(context, config.transmission)
    set_plant_parameters(h, context, config)


class DropSimulator:
    """The built drop diagrams of one structure and their Simulators, reused for every trial.

    `diagram`, `handles` and `simulator` are those at simulation.time_step (the only ones of a
    "fast" trial); an "accurate" trial also uses one at `fine_time_step`, built on first use.

    Args:
        config: the structure (`structural_key`) and the default numbers.
        meshcat: when given, `run` also replays each trial on it (leg, contact force), one frame
            every `visualization_period` [s] from release to the horizon: the closed-form fall
            and then the simulated states, on a diagram of its own, so the trial is the same as
            without it.
    """

    def __init__(self, config: Scenario, *, meshcat=None, visualization_period: float = 1 / 64):
        validate(config)
        self._key = structural_key(config)
        self._coarse = _StageDiagram(config, config.simulation.time_step)
        self.diagram, self.handles = self._coarse.diagram, self._coarse.handles
        self.simulator = self._coarse.simulator
        self._stage_diagrams = {config.simulation.time_step: self._coarse}
        self._structure = copy.deepcopy(config)
        self._slices = log_slices()
        self._meshcat = meshcat
        self._visualization_period = visualization_period
        self._viewer = None
        if meshcat is not None:
            self._viewer = make_drop_diagram(config, meshcat=meshcat,
                                             visualization_period=visualization_period)

    @property
    def key(self) -> tuple:
        return self._key

    def _stage_diagram(self, time_step: float) -> _StageDiagram:
        stage = self._stage_diagrams.get(time_step)
        if stage is None:
            stage = _StageDiagram(self._structure, time_step)
            self._stage_diagrams[time_step] = stage
        return stage

    def set_trial(self, config: Scenario, *, start_time: float = 0.0) -> None:
        """Resets the Context to the state of `config` at `start_time` in its closed-form fall
        (the release state for 0) and sets the trial's numeric parameters."""
        h = self.handles
        context = self.simulator.get_mutable_context()
        self.diagram.SetDefaultContext(context)
        context.SetTime(start_time)
        _set_parameters(h, context, config)
        plant_context = h.plant.GetMyMutableContextFromRoot(context)
        drop, leg = config.drop, config.leg
        q_knee = drop.initial_knee_angle
        h.knee.set_angle(plant_context, q_knee)
        h.hip.set_angle(plant_context, initial_hip_angle(leg, q_knee))
        z, zdot = slider_fall(config, start_time)
        h.slider.set_translation(plant_context, float(z))
        h.slider.set_translation_rate(plant_context, float(zdot))
        transmission_context = h.transmission.GetMyMutableContextFromRoot(context)
        transmission_context.get_mutable_discrete_state(0).SetFromVector(
            [config.transmission.gear_ratio * q_knee, 0.0])
        h.logger.FindMutableLog(context).Clear()

    def run(self, config: Scenario) -> DropResult:
        """Simulates one drop of `config` (validated) at its fidelity and returns its result."""
        validate(config)
        if structural_key(config) != self._key:
            raise ValueError("DropSimulator.run: config differs in its structural part "
                             "(leg geometry, ground model, time steps); use simulate_drop()")
        start = time.perf_counter()
        forced: list[float] = []
        previous = None
        while True:
            t, data, reason, stages, previous = self._simulate(config, forced, previous)
            series = self._series(config, t, data)
            if reason or len(forced) >= MAX_FINE_WINDOWS - 1:
                break
            missed = _uncovered_touchdowns(series, stages, config)
            if missed:
                # Again, with fine steps from FINE_LEAD before the first missed touchdown (a
                # bounce that matters, or a landing the look-ahead did not see coming).
                forced.append(missed[0] - FINE_LEAD)
                continue
            peak_time = _coarse_peak_time(series, stages, config)
            if peak_time is None:
                break
            forced.append(peak_time - PEAK_LEAD)
        wall = time.perf_counter() - start
        metrics = compute_metrics(series, config, failure=reason)
        result = DropResult(config=config, series=series, metrics=metrics, wall_time=wall,
                            fidelity=config.simulation.fidelity, stages=tuple(stages))
        if self._viewer is not None:
            self._replay(result)
        return result

    def _simulate(self, config: Scenario, forced: list[float], previous: TrialPass | None = None):
        """Runs one trial; returns (times, logged data, failure reason, stages, its `TrialPass`).

        "fast": the coarse diagram to the horizon.  "accurate": the coarse diagram one control
        period at a time while the foot is in the air, until it would reach the ground within
        FINE_LEAD (the configuration extrapolated with its velocity) or a time in `forced`
        comes; then the fine diagram, a period at a time until the foot touches down and on to
        fine_window after that; then the coarse diagram to the horizon (or the next `forced`).

        `previous` is the pass of the same trial without the last time in `forced`: the two are
        the same up to that time, so this pass continues from `previous`'s last checkpoint
        before it instead of simulating that part again.
        """
        sim, period = config.simulation, config.controller.period
        horizon, t = config.drop.horizon, flight_start_time(config)
        coarse = self._stage_diagram(sim.time_step)
        # set_trial works on the attributes diagram, handles and simulator.
        DropSimulator.set_trial(coarse, config, start_time=t)
        coarse.simulator.Initialize()
        if not fine_steps_apply(config):
            reason = _advance(coarse, horizon)
            times, data = coarse.log()
            return times, data, reason, [Stage(t, horizon, sim.time_step)], None
        fine = self._stage_diagram(fine_time_step(config))
        fine.set_parameters(config)
        watch = LandingWatch(config)
        pending = sorted(_on_period(f, period, math.floor) for f in forced)
        # A reflex that drives the knee in the air: fine steps from the start to the landing.
        hold = _reflex_in_flight(config)
        if hold:
            pending.insert(0, t)
        stages: list[Stage] = []
        pieces: list[tuple[np.ndarray, np.ndarray]] = []
        checkpoints: list[Checkpoint] = []
        current, begun, airborne, reason = coarse, t, True, ""
        resume = previous.checkpoint_before(_on_period(forced[-1], period, math.floor)) \
            if previous is not None and forced else None
        if resume is not None:
            t, begun, airborne, hold = resume.time, resume.begun, False, False
            pieces, stages = previous.pieces_until(resume), previous.stages[:resume.stages]
            checkpoints = [c for c in previous.checkpoints if c.time <= t + 1e-12]
            pending = [f for f in pending if f > t - 1e-12]  # not reached at the checkpoint
            context = coarse.simulator.get_mutable_context()
            context.SetTime(t)
            context.get_mutable_discrete_state().SetFrom(resume.state)
            coarse.handles.logger.FindMutableLog(context).Clear()
            coarse.simulator.Initialize()
        while t < horizon - 1e-12 and not reason:
            if current is coarse:
                if pending and pending[0] <= t + 1e-12 or (airborne and watch.landing(coarse)):
                    while pending and pending[0] <= t + 1e-12:
                        pending.pop(0)
                    current = _switch(coarse, fine, stages, pieces, begun)
                    begun, touchdown = t, None
                    continue
                if airborne:
                    t = _next_sample(t, period)
                else:  # landed: to the horizon, a checkpoint every CHECKPOINT_PERIOD
                    if not (checkpoints and checkpoints[-1].time >= t - 1e-12):
                        checkpoints.append(Checkpoint(
                            time=t, state=coarse.simulator.get_context().get_discrete_state()
                            .Clone(), pieces=len(pieces), stages=len(stages), begun=begun))
                    t = min([horizon, _on_period(t + CHECKPOINT_PERIOD, period, round)]
                            + [f for f in pending if f > t + 1e-12])
                reason = _advance(coarse, t)
                continue
            # The fine diagram: to the touchdown, then fine_window on.
            if touchdown is None:
                if watch.clearance(fine) <= 0.0:
                    touchdown = t
                    t = min(horizon, _on_period(t + sim.fine_window, period, math.ceil))
                elif t - begun > 4 * FINE_LEAD and not hold:  # the foot did not land after all
                    current = _switch(fine, coarse, stages, pieces, begun)
                    begun = t
                    continue
                else:
                    t = _next_sample(t, period)
                reason = _advance(fine, t)
                continue
            # Past fine_window: on while a forced window lasts or the link torque is still
            # near its peak (a late maximum gets the fine steps too), then coarse.
            late = [f for f in pending if f <= t + 1e-12]
            pending = [f for f in pending if f > t + 1e-12]
            end = max([t] + [_on_period(f + sim.fine_window, period, math.ceil) for f in late])
            if end <= t + 1e-12 and t - touchdown < MAX_FINE_EXTENSION and _near_peak(fine):
                end = _next_sample(t, period)
            if end > t + 1e-12:
                t = min(horizon, end)
                reason = _advance(fine, t)
                continue
            current = _switch(fine, coarse, stages, pieces, begun)
            begun, airborne, hold = t, False, False
        _switch(current, None, stages, pieces, begun)
        times = np.concatenate([piece[0] for piece in pieces])
        data = np.concatenate([piece[1] for piece in pieces], axis=1)
        return times, data, reason, stages, TrialPass(pieces, stages, checkpoints)

    def _series(self, config: Scenario, t: np.ndarray, data: np.ndarray) -> DropTimeSeries:
        s = self._slices
        reflex = config.reflex
        pulse = reflex_pulse(t, data[s["detection_time"]][0], reflex.t1, reflex.t2,
                             reflex.theta_r)
        if t.size == 0 or t[0] > 1e-12:
            n = t.size
            t, data = self._prepend_flight(config, t, data)
            pulse = np.concatenate([np.zeros(t.size - n), pulse])  # no pulse before the run
        z, q_hip, q_knee, zdot, qdot_hip, qdot_knee = data[s["plant_state"]]
        del zdot, qdot_hip
        leg, N = config.leg, config.transmission.gear_ratio
        x_foot, z_foot = FootKinematics(leg.thigh_length, leg.shank_length).foot_offset(
            q_hip, q_knee)
        theta_m, omega_m = data[s["motor_state"]]
        ctrl = data[s["controller_state"]]
        fields = ControllerState._fields
        current = data[s["current"]][0]
        grf = data[s["ground_reaction_force"]]
        return DropTimeSeries(
            time=t, slider_height=z, foot_clearance=z + z_foot - leg.foot_radius, foot_x=x_foot,
            hip_angle=q_hip, knee_angle=q_knee, knee_velocity=qdot_knee,
            motor_angle=theta_m / N, motor_velocity=omega_m / N,
            link_torque=data[s["link_torque"]][0],
            deflection_torque=data[s["deflection_torque"]][0],
            motor_torque_reflected=N * config.motor.torque_constant * current,
            current=current, voltage=ctrl[fields.index("voltage")],
            voltage_saturated=ctrl[fields.index("saturated")],
            torque_reference=ctrl[fields.index("torque_reference")],
            reflex=data[s["reflex"]][0],
            pulse=pulse,
            detection_time=data[s["detection_time"]][0],
            grf_normal=grf[1], grf_tangential=grf[0])

    def _prepend_flight(self, config: Scenario, t: np.ndarray, data: np.ndarray):
        """Adds the closed-form fall before the first logged sample, on the same time grid."""
        period = config.simulation.log_period
        first = t[0] if t.size else config.drop.horizon
        n = int(round(first / period))
        t_pre = np.arange(n) * period
        t_pre = t_pre[t_pre < first - 1e-12]
        pre = np.zeros((data.shape[0], t_pre.size))
        s = self._slices
        q_knee = config.drop.initial_knee_angle
        z, zdot = slider_fall(config, t_pre)
        state = pre[s["plant_state"]]
        state[0], state[1], state[2], state[3] = (z, initial_hip_angle(config.leg, q_knee),
                                                  q_knee, zdot)
        pre[s["plant_state"]] = state
        pre[s["motor_state"].start] = config.transmission.gear_ratio * q_knee
        pre[s["controller_state"].start + 2] = -1.0  # no sample taken
        pre[s["detection_time"].start] = 0.0 if config.reflex.trigger == "time" else -1.0
        return np.concatenate([t_pre, t]), np.concatenate([pre, data], axis=1)

    def _replay(self, result: DropResult) -> None:
        """Publishes `result` on the Meshcat, one frame per visualization period."""
        diagram, handles = self._viewer
        context = diagram.CreateDefaultContext()
        _set_parameters(handles, context, result.config)
        diagram.ExecuteInitializationEvents(context)
        plant_context = handles.plant.GetMyMutableContextFromRoot(context)
        rotor = handles.transmission.GetMyMutableContextFromRoot(context).\
            get_mutable_discrete_state(0)
        s = result.series
        N = result.config.transmission.gear_ratio
        period = self._visualization_period
        frames = np.arange(0.0, s.time[-1] + 0.5 * period, period)
        columns = (s.slider_height, s.hip_angle, s.knee_angle)
        rates = [np.gradient(x, s.time) for x in columns[:2]] + [s.knee_velocity]
        for t in frames[frames <= s.time[-1] + 1e-12]:
            q = [float(np.interp(t, s.time, x)) for x in columns]
            v = [float(np.interp(t, s.time, x)) for x in rates]
            handles.plant.SetPositionsAndVelocities(plant_context, q + v)
            rotor.SetFromVector([N * float(np.interp(t, s.time, s.motor_angle)),
                                 N * float(np.interp(t, s.time, s.motor_velocity))])
            context.SetTime(float(t))
            diagram.ForcedPublish(context)


def _uncovered_touchdowns(series: DropTimeSeries, stages: list[Stage], config: Scenario
                          ) -> list[float]:
    """Late touchdowns that need fine steps: those (the foot back on the ground after rising
    LIFTOFF_CLEARANCE) outside every fine stage whose next fine_window holds a link torque within
    PEAK_MARGIN of the trial's peak, when the trial has fine stages [s].

    A bounce that lands softly (a lower torque peak) does not set tau*, and the coarse step is
    accurate away from an impact, so it is left at the coarse step."""
    sim = config.simulation
    fine = [s for s in stages if s.time_step != sim.time_step]
    if not fine:
        return []
    c, t = series.foot_clearance, series.time
    tau = np.abs(series.link_torque)
    peak = float(np.max(tau)) if tau.size else 0.0
    missed, airborne = [], False
    for k in range(1, c.size):
        airborne = airborne or c[k] > LIFTOFF_CLEARANCE
        if airborne and c[k - 1] > 0.0 >= c[k]:
            airborne = False
            touchdown = float(t[k - 1] + (t[k] - t[k - 1]) * c[k - 1] / (c[k - 1] - c[k]))
            end = min(touchdown + sim.fine_window, config.drop.horizon)
            if any(s.start <= touchdown and end <= s.end + 1e-9 for s in fine):
                continue
            window = (t >= touchdown) & (t <= touchdown + sim.fine_window)
            if window.any() and np.max(tau[window]) >= (1.0 - PEAK_MARGIN) * peak:
                missed.append(touchdown)
    return missed


def _reflex_in_flight(config: Scenario) -> bool:
    """True when a timed reflex starts before the predicted touchdown (it moves the knee in
    the air, where the series spring rings at a frequency a 1 ms step does not resolve)."""
    reflex = config.reflex
    return (reflex.trigger == "time" and reflex.theta_r != 0.0 and reflex.t2 > reflex.t1
            and reflex.t1 < predicted_touchdown_time(config))


def _coarse_peak_time(series: DropTimeSeries, stages: list[Stage], config: Scenario
                      ) -> float | None:
    """The time of the peak |link torque| when it fell at the coarse step of a trial that has
    fine stages, else None [s]."""
    fine = [s for s in stages if s.time_step != config.simulation.time_step]
    tau = np.abs(series.link_torque)
    if not fine or tau.size == 0 or not np.all(np.isfinite(tau)):
        return None
    t = float(series.time[int(np.argmax(tau))])
    return None if any(s.start <= t <= s.end + 1e-9 for s in fine) else t


def _near_peak(stage: _StageDiagram) -> bool:
    """True when the last logged |link torque| of `stage` is within NEAR_PEAK of its largest."""
    tau = np.abs(stage.log()[1][log_slices()["link_torque"]][0])
    return tau.size > 0 and tau[-1] >= NEAR_PEAK * np.max(tau)


def _next_sample(t: float, period: float) -> float:
    """The control sample after t [s] (k T exactly, as Drake's periodic events)."""
    return (round(t / period) + 1) * period


def _advance(stage: _StageDiagram, t: float) -> str:
    """Advances `stage` to t; the failure reason ("" when none)."""
    try:
        stage.simulator.AdvanceTo(t)
    except RuntimeError as err:  # e.g. a solver failure
        return f"simulator error: {err}"
    return ""


def _switch(source: _StageDiagram, target: _StageDiagram | None, stages: list[Stage],
            pieces: list, begun: float) -> _StageDiagram | None:
    """Ends the stage of `source` begun at `begun` (its log into `pieces`) and continues from
    its state on `target`; returns `target`."""
    context = source.simulator.get_context()
    now = context.get_time()
    if now > begun + 1e-12 or (target is None and not stages):
        t, data = source.log()
        last = next((piece[0][-1] for piece in reversed(pieces) if piece[0].size), None)
        if last is not None and t.size and t[0] <= last + 1e-12:  # the hand-over sample
            t, data = t[1:], data[:, 1:]
        pieces.append((t, data))
        stages.append(Stage(begun, now, source.handles.motor.time_step))
    if target is not None:
        target.take_over(source)
        target.simulator.Initialize()
    return target


# One cache per thread: a DropSimulator's Contexts are not shared, and with no Python system in
# the diagram `Simulator.AdvanceTo` releases the GIL, so threads that each own their simulators
# run trials in parallel.  A sampled robot of the robust studies is not a new structure (its
# numbers are set in the Context, `model.plant_parameters`); a leg geometry, a ground model or a
# time step is.
_THREAD_SIMULATORS = threading.local()
MAX_SIMULATORS = 8  # structures kept per thread


def get_simulator(config: Scenario) -> DropSimulator:
    """This thread's `DropSimulator` for the structure of `config` (built on first use).

    The `MAX_SIMULATORS` most recently used structures are kept; older ones are dropped, so a
    process that simulates many different legs or grounds does not grow without bound.
    """
    simulators = getattr(_THREAD_SIMULATORS, "simulators", None)
    if simulators is None:
        simulators = _THREAD_SIMULATORS.simulators = collections.OrderedDict()
    key = structural_key(config)
    simulator = simulators.get(key)
    if simulator is None:
        simulator = DropSimulator(config)
        simulators[key] = simulator
        while len(simulators) > MAX_SIMULATORS:
            simulators.popitem(last=False)
    else:
        simulators.move_to_end(key)
    return simulator


def simulate_drop(config: Scenario, reflex=None) -> DropResult:
    """Simulates one drop at the fidelity of `config` (simulation.fidelity).

    Args:
        config: the trial (validated here).
        reflex: None (use config.reflex), a `ReflexConfig`, a `drake_hopleg.landing.reflex.Reflex`
            or (t1, t2, theta_r) in (s since release, s since release, rad > 0 = retraction).

    Returns:
        a `DropResult` with the time series, the metrics, the config actually used and the
        fidelity and stages it was simulated at.
    """
    config = _with_reflex(config, reflex)
    return get_simulator(config).run(config)  # validates once (and at the first build)
