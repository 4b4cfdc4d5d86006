"""The ground: a half-space carrying the paper's linear spring-damper, and a GRF sensor."""

from __future__ import annotations

import math

from pydrake.geometry import (
    AddCompliantHydroelasticPropertiesForHalfSpace,
    AddContactMaterial,
    HalfSpace,
    ProximityProperties,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults, CoulombFriction
from pydrake.systems.framework import LeafSystem

from drake_hopleg.config import GroundConfig, LegConfig
from drake_hopleg.model import GROUND_POINT_STIFFNESS, GROUND_RELAXATION_TIME


def hydroelastic_modulus(ground: GroundConfig, leg: LegConfig) -> float:
    """Hydroelastic modulus E [Pa] of the ground slab that mimics the linear ground K.

    A rigid sphere of radius R pressed a depth x into a compliant slab of thickness t with
    pressure p = E d / t carries F = pi E R x^2 / t (cap radius a^2 = 2 R x).  Its secant stiffness
    F/x equals K at the reference depth x_ref:  E = K t / (pi R x_ref).  Softer than the linear law
    below x_ref, stiffer above it.  Dissipation stays SAP's relaxation time D/K on the foot.
    """
    return (ground.stiffness * ground.hydroelastic_slab_thickness
            / (math.pi * leg.foot_radius * ground.hydroelastic_reference_depth))


def register_ground(plant, ground: GroundConfig, leg: LegConfig) -> None:
    """Adds the ground half-space (z = 0, normal +z) to `plant` as a collision geometry.

    The ground is near-rigid in point contact (k = 1e12 N/m, relaxation time 0) so that the
    foot's own K and D/K give exactly F_n = max(0, K x + D xdot) under SAP; in the hydroelastic
    option it is a compliant slab (modulus from `hydroelastic_modulus`).
    """
    props = ProximityProperties()
    friction = CoulombFriction(ground.friction, ground.friction)
    AddContactMaterial(point_stiffness=GROUND_POINT_STIFFNESS, friction=friction,
                       properties=props)
    props.AddProperty("material", "relaxation_time", GROUND_RELAXATION_TIME)
    if ground.contact_model == "hydroelastic":
        AddCompliantHydroelasticPropertiesForHalfSpace(
            slab_thickness=ground.hydroelastic_slab_thickness,
            hydroelastic_modulus=hydroelastic_modulus(ground, leg), properties=props)
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(), HalfSpace(),
                                    "ground_collision", props)


class GroundReactionSensor(LeafSystem):
    """The total force of the ground on the leg, from the plant's contact results.

    .. pydrake_system::

        name: GroundReactionSensor
        input_ports:
        - contact_results
        output_ports:
        - ground_reaction_force

    Ports:
        contact_results: `ContactResults` of the plant (point pairs and hydroelastic surfaces).
        ground_reaction_force: [F_x (tangential, +x forward), F_z (normal, up)] [N], the force
            of the ground on the leg summed over every contact (foot, knee, base).
    """

    def __init__(self, plant):
        super().__init__()
        self._world = plant.world_body().index()
        self._plant = plant
        self._contact_results = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate())
        self.DeclareVectorOutputPort("ground_reaction_force", 2, self._calc,
                                     prerequisites_of_calc={self._contact_results.ticket()})
        self._ground_geometries: set | None = None

    def _calc(self, context, output):
        results: ContactResults = self._contact_results.Eval(context)
        fx = fz = 0.0
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            f_on_B = info.contact_force()
            sign = -1.0 if info.bodyB_index() == self._world else 1.0
            fx += sign * f_on_B[0]
            fz += sign * f_on_B[2]
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            f_on_A = info.F_Ac_W().translational()
            # The ground is body A exactly when the surface's geometry M is the ground.
            ground_is_A = info.contact_surface().id_M() in self._ground_ids()
            sign = -1.0 if ground_is_A else 1.0
            fx += sign * f_on_A[0]
            fz += sign * f_on_A[2]
        output.SetAtIndex(0, fx)
        output.SetAtIndex(1, fz)

    def _ground_ids(self) -> set:
        if self._ground_geometries is None:
            self._ground_geometries = set(
                self._plant.GetCollisionGeometriesForBody(self._plant.world_body()))
        return self._ground_geometries
