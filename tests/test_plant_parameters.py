"""Sampled robots set in the Context of one built diagram (`drake_hopleg.model.plant_parameters`)
against robots built with those values: bitwise the same plant, contact law and drop."""

from __future__ import annotations

import copy
import resource

import numpy as np
import pytest

from drake_hopleg.diagram import structural_key
from drake_hopleg.model.plant_parameters import as_built
from drake_hopleg.robust.uncertainty import load_uncertainty
from drake_hopleg.scenario import load_scenario
from drake_hopleg.trial import simulate
from drake_hopleg.trial.flight import predicted_touchdown_time
from drake_hopleg.trial.simulate import DropSimulator, get_simulator

# Many digits on purpose: the built robot carries them rounded to 6 (the URDF), so must the
# Context.
INERTIAL = dict(base_mass=7.3456789, thigh_mass=4.4123456, shank_mass=1.0345678,
                thigh_inertia=0.041234567, shank_inertia=0.013345678)
CENTRES = dict(thigh_com=0.081234567, shank_com=0.23456789)
DAMPING = dict(slider_damping=3.1234567, hip_damping=0.031234567, knee_damping=1.7654321)
GROUND = dict(stiffness=52345.678, damping=1312.3456, friction=0.61234567)


def _nominal(fidelity: str = "fast"):
    config = load_scenario("compliant", overrides=[f"simulation.fidelity={fidelity}"])
    config.drop.horizon = 0.3
    return config


def _sampled(base, leg=None, ground=None):
    config = copy.deepcopy(base)
    for name, value in (leg or {}).items():
        setattr(config.leg, name, value)
    for name, value in (ground or {}).items():
        setattr(config.ground, name, value)
    return config


def _plant_numbers(sim: DropSimulator, config):
    """Inertias, joint damping and contact properties as the plant and SceneGraph read them."""
    sim.set_trial(config)
    h, context = sim.handles, sim.simulator.get_context()
    plant_context = h.plant.GetMyContextFromRoot(context)
    numbers = []
    for body in ("base", "thigh", "shank"):
        M = h.plant.GetBodyByName(body).CalcSpatialInertiaInBodyFrame(plant_context)
        numbers += [M.get_mass(), *M.get_com(), *M.CalcRotationalInertia().CopyToFullMatrix3()
                    .ravel()]
    numbers += [j.GetDampingVector(plant_context)[0] for j in (h.slider, h.hip, h.knee)]
    query = h.scene_graph.get_query_output_port().Eval(
        h.scene_graph.GetMyContextFromRoot(context))
    for body in ("world", "base", "thigh", "foot"):
        b = h.plant.world_body() if body == "world" else h.plant.GetBodyByName(body)
        for geometry in h.plant.GetCollisionGeometriesForBody(b):
            props = query.inspector().GetProximityProperties(geometry)
            friction = props.GetProperty("material", "coulomb_friction")
            numbers += [props.GetProperty("material", "point_contact_stiffness"),
                        props.GetProperty("material", "relaxation_time"),
                        friction.static_friction(), friction.dynamic_friction()]
    return np.array(numbers)


def _same_drop(a, b) -> None:
    for name, x in a.series.as_dict().items():
        np.testing.assert_array_equal(x, getattr(b.series, name), err_msg=name)
    assert a.metrics.peak_link_torque == b.metrics.peak_link_torque


@pytest.mark.parametrize("leg,ground", [(INERTIAL, None), (CENTRES, None), (DAMPING, None),
                                        (None, GROUND)],
                         ids=["inertia", "centre_of_mass", "damping", "ground"])
def test_context_robot_is_the_built_robot(leg, ground):
    base = _nominal()
    config = _sampled(base, leg, ground)
    assert structural_key(config) == structural_key(base)
    reused, built = DropSimulator(base), DropSimulator(config)
    numbers = _plant_numbers(reused, config)
    np.testing.assert_array_equal(numbers, _plant_numbers(built, config))
    # ... and differs from the nominal robot where it should.
    assert np.count_nonzero(numbers != _plant_numbers(built, base)) >= 2
    _same_drop(reused.run(config), built.run(config))
    # The nominal robot afterwards: nothing of the sampled one is left in the Context.
    _same_drop(reused.run(base), DropSimulator(base).run(base))


def test_sampled_models_share_one_diagram_at_both_fidelities():
    model = load_uncertainty("default")
    for fidelity in ("fast", "accurate"):
        base = load_scenario("rigid", overrides=[f"simulation.fidelity={fidelity}"])
        values = model.sample(2, seed=11)
        configs = [model.apply(base, v) for v in values]
        assert len({structural_key(c) for c in configs + [base]}) == 1
        shared = get_simulator(base)
        for config in configs:
            assert get_simulator(config) is shared
            _same_drop(shared.run(config), DropSimulator(config).run(config))


def test_structure_still_separates_what_the_context_cannot_set():
    base = _nominal()
    longer = _sampled(base, {"shank_length": 0.45})
    limited = _sampled(base, {"knee_upper_limit": 2.5})
    hydro = _sampled(base, None, {"contact_model": "hydroelastic"})
    hydro_stiffer = _sampled(hydro, None, {"stiffness": 40e3})
    keys = [structural_key(c) for c in (base, longer, limited, hydro, hydro_stiffer)]
    assert len(set(keys)) == 5


def test_as_built_rounds_like_the_urdf():
    assert as_built(0.041234567) == 0.0412346
    assert as_built(1.0 / 30.0) == 0.0333333
    assert as_built(30000.0) == 30000.0


def _rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@pytest.mark.slow
def test_memory_flat_over_1000_sampled_robots():
    """1,000 sampled robots on one diagram: no new diagram and no memory growth (building one
    per robot kept ~5 MB each).  Each robot is set and stepped through its touchdown."""
    model = load_uncertainty("default")
    base = _nominal()
    base.drop.horizon = predicted_touchdown_time(base) + 0.01
    values = model.sample(1000, seed=5)
    vars(simulate._THREAD_SIMULATORS).clear()  # this thread's simulator cache
    sim = get_simulator(model.apply(base, values[0]))
    for v in values[:50]:  # warm-up: caches, allocator pools
        sim.run(model.apply(base, v))
    before = _rss_mb()
    for v in values:
        config = model.apply(base, v)
        assert get_simulator(config) is sim
        sim.run(config)
    growth = _rss_mb() - before
    assert len(simulate._THREAD_SIMULATORS.simulators) == 1
    assert growth < 20.0, f"RSS grew {growth:.1f} MB over 1,000 sampled robots"
