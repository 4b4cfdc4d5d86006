"""The robot's numbers that live in the Context: masses, centres of mass, inertias, joint damping
and the ground's point-contact law, set per trial in a built drop diagram.

A sampled robot of the robustness and sensitivity studies differs from the nominal one in these
numbers only (`drake_hopleg.robust.uncertainty`), so one built diagram serves every sampled robot
(`drake_hopleg.diagram.structural_key` leaves them out, `plant_structure`):

- each link's spatial inertia, `RigidBody.SetSpatialInertiaInBodyFrame` (the mass, the centre of
  mass on the link's axis and the central inertia I_xx = I_yy = I_zz of `model.urdf`);
- each joint's viscous damping, `Joint.SetDampingVector` (a parameter of the plant's Context,
  which SAP reads every step);
- the ground law of the leg's collision geometries (point stiffness K, relaxation time D/K,
  Coulomb friction mu) and the ground half-space's friction, `SceneGraph.AssignRole(context,
  source_id, geometry_id, properties, RoleAssign.kReplace)` on the SceneGraph's Context, which
  the plant's contact queries read.  SAP combines the two sides' point stiffnesses in series and
  adds their relaxation times; the ground side stays near rigid (`model.ground`), so the foot's
  K and D/K set the law.  A role is replaced only where the Context's law differs (a trial of the
  diagram's own numbers replaces none), and without the geometry's hydroelastic properties,
  which point contact does not read and whose mesh a replacement would rebuild.

The values set are those a diagram built for the config carries: the URDF writes the leg's
numbers with 6 significant digits (`model.urdf.leg_urdf`), so they are rounded the same way
(`as_built`), and the ground half-space's friction is exact (`model.ground.register_ground`).
A robot set here is therefore bitwise the robot built from its values
(tests/test_plant_parameters.py).

The hydroelastic ground keeps its numbers structural: its slab's modulus is part of the
geometry's hydroelastic representation, built with the diagram.
"""

from __future__ import annotations

import dataclasses

from pydrake.geometry import ProximityProperties, RoleAssign
from pydrake.multibody.plant import CoulombFriction
from pydrake.multibody.tree import RotationalInertia, SpatialInertia

from drake_hopleg.model.ground import GROUND_POINT_STIFFNESS, GROUND_RELAXATION_TIME
from drake_hopleg.model.urdf import BASE_INERTIA
from drake_hopleg.scenario import Scenario

# The LegConfig fields set in the Context (the rest -- lengths, foot radius, joint limits -- are
# structural).
CONTEXT_LEG_FIELDS = ("base_mass", "thigh_mass", "shank_mass", "thigh_com", "shank_com",
                      "thigh_inertia", "shank_inertia", "slider_damping", "hip_damping",
                      "knee_damping")
# The GroundConfig fields set in the Context for point contact.
CONTEXT_GROUND_FIELDS = ("stiffness", "damping", "friction")
# The leg's bodies that carry collision geometry with the ground law (`model.urdf`).
_COLLISION_BODIES = ("base", "thigh", "foot")


def as_built(value: float) -> float:
    """`value` as the generated URDF carries it (6 significant digits, `model.urdf`)."""
    return float(f"{value:.6g}")


def _context_ground_fields(config: Scenario) -> tuple[str, ...]:
    return CONTEXT_GROUND_FIELDS if config.ground.contact_model == "point" else ()


def plant_structure(config: Scenario) -> tuple:
    """The leg and ground numbers a built plant depends on: every field of `config.leg` and
    `config.ground` except those `set_plant_parameters` sets in the Context."""
    leg = tuple((f.name, getattr(config.leg, f.name)) for f in dataclasses.fields(config.leg)
                if f.name not in CONTEXT_LEG_FIELDS)
    ground_fields = _context_ground_fields(config)
    ground = tuple((f.name, getattr(config.ground, f.name))
                   for f in dataclasses.fields(config.ground) if f.name not in ground_fields)
    return leg, ground


def _link_inertia(mass: float, com: float, inertia: float) -> SpatialInertia:
    """M_BBo_B of a link: `mass` [kg] with its centre `com` [m] below the link's origin on its
    axis and central inertia `inertia` [kg m^2] about each axis (as in the URDF)."""
    return SpatialInertia.MakeFromCentralInertia(
        as_built(mass), [0.0, 0.0, -as_built(com)],
        RotationalInertia(*(3 * [as_built(inertia)])))


def set_plant_parameters(handles, context, config: Scenario) -> None:
    """Sets the robot's Context numbers (module doc) of `config` in the root `context` of a
    drop diagram with `handles` (`drake_hopleg.diagram.DropDiagramHandles`)."""
    plant, leg = handles.plant, config.leg
    plant_context = plant.GetMyMutableContextFromRoot(context)
    for body, mass, com, inertia in (
            ("base", leg.base_mass, 0.0, BASE_INERTIA),
            ("thigh", leg.thigh_mass, leg.thigh_com, leg.thigh_inertia),
            ("shank", leg.shank_mass, leg.shank_com, leg.shank_inertia)):
        plant.GetBodyByName(body).SetSpatialInertiaInBodyFrame(
            plant_context, _link_inertia(mass, com, inertia))
    for joint, damping in ((handles.slider, leg.slider_damping), (handles.hip, leg.hip_damping),
                           (handles.knee, leg.knee_damping)):
        joint.SetDampingVector(plant_context, [as_built(damping)])
    if not _context_ground_fields(config):
        return
    ground = config.ground
    scene_graph = handles.scene_graph
    scene_graph_context = scene_graph.GetMyMutableContextFromRoot(context)
    current = scene_graph.get_query_output_port().Eval(scene_graph_context).inspector()
    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    leg_mu, ground_mu = as_built(ground.friction), ground.friction
    leg_law = (as_built(ground.stiffness), as_built(ground.damping / ground.stiffness), leg_mu,
               leg_mu)
    ground_law = (GROUND_POINT_STIFFNESS, GROUND_RELAXATION_TIME, ground_mu, ground_mu)
    targets = [(plant.GetBodyByName(body), leg_law) for body in _COLLISION_BODIES]
    for body, law in targets + [(plant.world_body(), ground_law)]:
        for geometry in plant.GetCollisionGeometriesForBody(body):
            if _law(current.GetProximityProperties(geometry)) == law:
                continue  # already so in this Context (e.g. the diagram's own numbers)
            scene_graph.AssignRole(scene_graph_context, source, geometry,
                                   _point_properties(inspector, geometry, law),
                                   RoleAssign.kReplace)


def _law(props) -> tuple[float, float, float, float]:
    """(point stiffness [N/m], relaxation time [s], static and dynamic friction [-]) of
    proximity properties."""
    friction = props.GetProperty("material", "coulomb_friction")
    return (props.GetProperty("material", "point_contact_stiffness"),
            props.GetProperty("material", "relaxation_time"), friction.static_friction(),
            friction.dynamic_friction())


def _point_properties(inspector, geometry, law) -> ProximityProperties:
    """The geometry's model properties with the point-contact `law` (`_law`), without the
    hydroelastic group: the plant's point contact does not read it, and replacing a role with
    it rebuilds the geometry's hydroelastic mesh (about 60 ms a geometry)."""
    props = ProximityProperties(inspector.GetProximityProperties(geometry))
    stiffness, relaxation, mu_static, mu_dynamic = law
    props.UpdateProperty("material", "point_contact_stiffness", stiffness)
    props.UpdateProperty("material", "relaxation_time", relaxation)
    props.UpdateProperty("material", "coulomb_friction", CoulombFriction(mu_static, mu_dynamic))
    if props.HasGroup("hydroelastic"):
        for name in list(props.GetPropertiesInGroup("hydroelastic")):
            props.RemoveProperty("hydroelastic", name)
    return props
