"""The foot's traction metrics of a landing (`trial.metrics.foot_traction`, issue 19 section 8):
against a constructed series with a closed-form answer, and against the foot position computed
independently by the MultibodyPlant from the logged joint angles."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drake_hopleg.scenario import load_scenario
from drake_hopleg.trial.metrics import (
    SLIDING_RATIO,
    DropTimeSeries,
    foot_traction,
)


def _series(t: np.ndarray, foot_x: np.ndarray, f_n: np.ndarray, f_t: np.ndarray):
    zeros = np.zeros_like(t)
    fields = {f.name: zeros for f in dataclasses.fields(DropTimeSeries)}
    fields.update(time=t, foot_x=foot_x, grf_normal=f_n, grf_tangential=f_t)
    return DropTimeSeries(**fields)


def test_foot_traction_closed_form() -> None:
    config = load_scenario("compliant")
    mu = config.ground.friction
    dt = 1e-3
    t = np.arange(0.0, 0.4, dt)
    impact = 0.1
    # Stance 0.1-0.2 s (F_n = 500 N, stuck: F_t = 0.2 mu F_n, foot still); flight 0.2-0.3 s
    # (no force, the foot swings 4 cm); stance from 0.3 s, sliding at 0.5 m/s for 20 ms on the
    # cone (F_t = mu F_n), then stuck.
    stance1 = (t >= impact) & (t < 0.2)
    flight = (t >= 0.2) & (t < 0.3)
    slide = (t >= 0.3) & (t < 0.32)
    f_n = np.where(stance1 | (t >= 0.3), 500.0, 0.0)
    f_t = np.where(stance1, 0.2 * mu * 500.0, 0.0) + np.where(slide, -mu * 500.0, 0.0)
    x = np.zeros_like(t)
    x[flight] = -0.4 * (t[flight] - 0.2)  # -4 cm over the flight
    x[t >= 0.3] = -0.04 - 0.5 * np.clip(t[t >= 0.3] - 0.3, 0.0, 0.02)  # 1 cm slide
    traction = foot_traction(_series(t, x, f_n, f_t), config, impact)
    assert traction["peak_tangential_grf"] == pytest.approx(mu * 500.0)
    assert traction["peak_friction_ratio"] == pytest.approx(1.0)
    # In contact only the 1 cm slide counts (the 4 cm of flight do not).
    assert traction["ground_slip"] == pytest.approx(0.01, abs=1e-9)
    assert traction["sliding_time"] == pytest.approx(0.02, abs=1.5 * dt)
    assert SLIDING_RATIO < 1.0


def test_foot_slip_matches_the_plant_kinematics() -> None:
    """foot_slip (the closed-form FootKinematics of the logged angles) equals the foot body's x
    travel that the MultibodyPlant computes from the same angles; the first landing's foot
    sticks: from 2 ms after touchdown until the foot leaves the ground the friction ratio stays
    inside the cone."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from drake_hopleg.model.urdf import configure_parser, leg_urdf
    from drake_hopleg.trial.simulate import simulate_drop

    config = load_scenario("compliant")
    result = simulate_drop(config)
    series, metrics = result.series, result.metrics
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    configure_parser(parser)
    parser.AddModelsFromString(leg_urdf(config.leg, config.ground), "urdf")
    plant.Finalize()
    context = plant.CreateDefaultContext()
    foot = plant.GetBodyByName("foot")
    x = np.empty_like(series.time)
    for k, q in enumerate(zip(series.slider_height, series.hip_angle, series.knee_angle,
                              strict=True)):
        plant.SetPositions(context, np.array(q))
        x[k] = plant.EvalBodyPoseInWorld(context, foot).translation()[0]
    after = series.time >= metrics.impact_time
    k_impact = int(np.searchsorted(series.time, metrics.impact_time))
    assert metrics.foot_slip == pytest.approx(np.max(np.abs(x[after] - x[k_impact])), abs=1e-6)
    contact = after & (series.grf_normal > 0.0)
    both = contact[1:] & contact[:-1]
    assert metrics.ground_slip == pytest.approx(np.sum(np.abs(np.diff(x))[both]), abs=1e-6)
    # The numbers of the report: a few cm of x travel, nearly all of it in the air.
    assert 0.03 < metrics.foot_slip < 0.07 and metrics.ground_slip < 0.005
    first = (series.time > metrics.impact_time + 0.002) & (series.grf_normal >= 10.0)
    first &= series.time < series.time[np.flatnonzero(after & (series.grf_normal == 0.0))[0]]
    ratio = np.abs(series.grf_tangential[first]) / (config.ground.friction
                                                   * series.grf_normal[first])
    assert ratio.max() < SLIDING_RATIO  # inside the cone up to lift-off (0.53 at 10 N)
    loaded = series.grf_normal[first] > 100.0
    assert ratio[loaded].max() < 0.45  # and far inside it under load
