"""The parts of an "accurate" trial: its stages, the checkpoints a later pass of the same trial
continues from, and the watch that sees a landing coming (`drake_hopleg.trial.simulate`).
"""

from __future__ import annotations

from dataclasses import dataclass

from drake_hopleg.model.kinematics import FootKinematics
from drake_hopleg.scenario import Scenario

# The fine steps start when the foot, extrapolated FINE_LEAD ahead, comes this close [m].
LANDING_MARGIN = 2e-3
# The fine steps of an "accurate" trial start this long before a touchdown [s]: more than the
# error of the predicted touchdown (0.1 ms with the closed-form fall, half a step with a
# simulated fall at 1 ms).
FINE_LEAD = 3e-3


@dataclass(frozen=True)
class Stage:
    """A part [start, end] of a trial simulated at one plant step [s]."""

    start: float
    end: float
    time_step: float


@dataclass
class Checkpoint:
    """The coarse diagram's state at `time` of an "accurate" pass, after the landing, and how far
    the pass had come: `pieces` closed log pieces and `stages` stages before the coarse stage
    begun at `begun` that runs through `time`."""

    time: float
    state: object  # the coarse root Context's DiscreteValues
    pieces: int
    stages: int
    begun: float


@dataclass
class TrialPass:
    """What one pass of an "accurate" trial recorded: its log pieces, stages and checkpoints."""

    pieces: list
    stages: list
    checkpoints: list

    def checkpoint_before(self, time: float) -> Checkpoint | None:
        """The last checkpoint at or before `time` [s], if any."""
        earlier = [c for c in self.checkpoints if c.time <= time + 1e-12]
        return earlier[-1] if earlier else None

    def pieces_until(self, checkpoint: Checkpoint) -> list:
        """The log pieces up to `checkpoint`: the closed ones, then the samples of the coarse
        stage it is in up to its time."""
        times, data = self.pieces[checkpoint.pieces]
        keep = times <= checkpoint.time + 1e-12
        before = self.pieces[:checkpoint.pieces]
        return before + [(times[keep], data[:, keep])] if keep.any() else before


class LandingWatch:
    """The foot's clearance above the ground from a diagram's plant state, and whether the
    foot will reach the ground within FINE_LEAD (its configuration extrapolated with its
    velocity, plus LANDING_MARGIN).  A `stage` is a built drop diagram with its Simulator (the
    `handles.plant` and `simulator` attributes of `drake_hopleg.trial.simulate`'s stages)."""

    def __init__(self, config: Scenario):
        leg = config.leg
        self._kinematics = FootKinematics(leg.thigh_length, leg.shank_length)
        self._radius = leg.foot_radius

    def _state(self, stage):
        plant = stage.handles.plant
        return plant.GetPositionsAndVelocities(
            plant.GetMyContextFromRoot(stage.simulator.get_context())).tolist()

    def _clearance(self, z: float, q_hip: float, q_knee: float) -> float:
        return z + float(self._kinematics.foot_offset(q_hip, q_knee)[1]) - self._radius

    def clearance(self, stage) -> float:
        """The clearance of the foot's lowest point above the ground now [m]."""
        z, q_hip, q_knee = self._state(stage)[:3]
        return self._clearance(z, q_hip, q_knee)

    def landing(self, stage) -> bool:
        """True when the foot is, or within FINE_LEAD will be, within LANDING_MARGIN of the
        ground."""
        z, q_hip, q_knee, zdot, qdot_hip, qdot_knee = self._state(stage)
        ahead = self._clearance(z + FINE_LEAD * zdot, q_hip + FINE_LEAD * qdot_hip,
                                q_knee + FINE_LEAD * qdot_knee)
        return min(ahead, self._clearance(z, q_hip, q_knee)) <= LANDING_MARGIN


