"""The leg model: URDF text from the configuration, the `drake_hopleg` package, and the geometry.

The committed ``urdf/hopleg.urdf`` is ``leg_urdf(LegConfig(), GroundConfig())`` (a test checks it
is current).  A config with non-default leg or ground numbers is parsed from the generated text;
the default one from the packaged file through ``package://drake_hopleg/hopleg.urdf``.

Frames (all in the x-z plane, the pitch axis is y):
    world -- slider (prismatic, +z up)          --> base  (hip housing; origin at the hip axis)
    base  -- hip (revolute, axis -y)            --> thigh (origin at the hip, thigh along -z)
    thigh -- knee (revolute, axis +y)           --> shank (origin at the knee, shank along -z)
    shank -- fixed                              --> foot  (sphere centre at the shank tip)
q_hip > 0 swings the thigh forward (+x); q_knee > 0 flexes the knee (the shank swings back, -x).
"""

from __future__ import annotations

import importlib.resources
import math
from dataclasses import dataclass
from pathlib import Path

from drake_hopleg.config import GroundConfig, LegConfig

PACKAGE_NAME = "drake_hopleg"
URDF_URL = "package://drake_hopleg/hopleg.urdf"
MODEL_NAME = "hopleg"

# Ground-side contact parameters: a near-rigid ground so that the foot's own K and relaxation
# time set the law exactly (point stiffnesses combine in series, relaxation times add).
GROUND_POINT_STIFFNESS = 1e12  # N/m
GROUND_RELAXATION_TIME = 0.0  # s

# Extra collision geometry that keeps a deep retraction from driving the leg through the floor.
BASE_BOX_SIZE = (0.12, 0.10, 0.08)  # m, centred on the hip axis
KNEE_SPHERE_RADIUS = 0.03  # m, on the thigh at the knee axis


def model_directory() -> Path:
    """The folder that holds ``package.xml`` and ``hopleg.urdf``.

    In an installed wheel it is the ``drake_hopleg.urdf`` resource package; in a source checkout,
    the top-level ``urdf/`` folder.
    """
    try:
        resource = importlib.resources.files("drake_hopleg.urdf")
        candidate = Path(str(resource))
        if (candidate / "package.xml").is_file():
            return candidate
    except (ModuleNotFoundError, TypeError):
        pass
    candidate = Path(__file__).resolve().parents[1] / "urdf"
    if (candidate / "package.xml").is_file():
        return candidate
    raise FileNotFoundError("drake_hopleg: cannot find the model folder (package.xml)")


def configure_parser(parser) -> None:
    """Registers the ``drake_hopleg`` package with a `pydrake.multibody.parsing.Parser`."""
    parser.package_map().AddPackageXml(str(model_directory() / "package.xml"))


def initial_hip_angle(leg: LegConfig, knee_angle: float) -> float:
    """The hip angle that puts the foot directly under the hip for a given knee flexion [rad].

    Foot x = l1 sin(a) + l2 sin(a - q_knee) = 0  =>  a = atan2(l2 sin q_knee, l1 + l2 cos q_knee).
    For the default leg and a 90 deg knee this is 54.29 deg.
    """
    return math.atan2(leg.shank_length * math.sin(knee_angle),
                      leg.thigh_length + leg.shank_length * math.cos(knee_angle))


@dataclass(frozen=True)
class FootKinematics:
    """Closed-form planar kinematics of the foot-sphere centre relative to the hip [m]."""

    thigh_length: float
    shank_length: float

    def foot_offset(self, q_hip, q_knee):
        """(x, z) of the foot centre relative to the hip; z < 0 below the hip."""
        import numpy as np

        x = self.thigh_length * np.sin(q_hip) + self.shank_length * np.sin(q_hip - q_knee)
        z = -self.thigh_length * np.cos(q_hip) - self.shank_length * np.cos(q_hip - q_knee)
        return x, z


def initial_slider_height(leg: LegConfig, knee_angle: float, clearance: float) -> float:
    """Slider (hip) height z that puts the foot's lowest point `clearance` above the ground."""
    hip = initial_hip_angle(leg, knee_angle)
    _, z_foot = FootKinematics(leg.thigh_length, leg.shank_length).foot_offset(hip, knee_angle)
    return clearance + leg.foot_radius - float(z_foot)


def _inertial(mass: float, com_z: float, inertia: float) -> str:
    # Planar model: only Iyy matters; Ixx = Izz = Iyy keeps the tensor physically valid.
    return (f'    <inertial>\n      <origin xyz="0 0 {com_z:.6g}"/>\n'
            f'      <mass value="{mass:.6g}"/>\n'
            f'      <inertia ixx="{inertia:.6g}" ixy="0" ixz="0" iyy="{inertia:.6g}" iyz="0" '
            f'izz="{inertia:.6g}"/>\n    </inertial>\n')


def _proximity(ground: GroundConfig) -> str:
    relaxation = ground.damping / ground.stiffness
    return (f'        <drake:proximity_properties>\n'
            f'          <drake:point_contact_stiffness value="{ground.stiffness:.6g}"/>\n'
            f'          <drake:relaxation_time value="{relaxation:.6g}"/>\n'
            f'          <drake:mu_dynamic value="{ground.friction:.6g}"/>\n'
            f'          <drake:mu_static value="{ground.friction:.6g}"/>\n'
            f'          <drake:rigid_hydroelastic/>\n'
            f'          <drake:mesh_resolution_hint value="0.004"/>\n'
            f'        </drake:proximity_properties>\n')


def leg_urdf(leg: LegConfig, ground: GroundConfig) -> str:
    """The URDF of the leg for the given numbers (see the module docstring for the frames).

    The foot sphere carries the ground law: point stiffness K and relaxation time D/K (SAP's
    Kelvin-Voigt law F = K x + D xdot), Coulomb friction mu; it is also a rigid hydroelastic
    geometry, used against the compliant ground slab when ground.contact_model = 'hydroelastic'.
    """
    l1, l2 = leg.thigh_length, leg.shank_length
    prox = _proximity(ground)
    bx, by, bz = BASE_BOX_SIZE
    return f"""<?xml version="1.0"?>
<!-- Generated by drake_hopleg.model.leg_urdf from the default configuration; do not edit.
     Regenerate with `hopleg model`.  Sources of every number: urdf/README.md. -->
<robot name="{MODEL_NAME}" xmlns:drake="http://drake.mit.edu">
  <link name="base">
{_inertial(leg.base_mass, 0.0, 0.01)}    <visual>
      <geometry><box size="{bx} {by} {bz}"/></geometry>
      <material name="carriage"><color rgba="0.3 0.3 0.35 1"/></material>
    </visual>
    <collision name="base_collision">
      <geometry><box size="{bx} {by} {bz}"/></geometry>
{prox}    </collision>
  </link>
  <link name="thigh">
{_inertial(leg.thigh_mass, -leg.thigh_com, leg.thigh_inertia)}    <visual>
      <origin xyz="0 0 {-l1 / 2:.6g}"/>
      <geometry><cylinder radius="0.025" length="{l1:.6g}"/></geometry>
      <material name="thigh"><color rgba="0.2 0.45 0.8 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0 {-l1:.6g}"/>
      <geometry><sphere radius="{KNEE_SPHERE_RADIUS}"/></geometry>
      <material name="knee"><color rgba="0.9 0.6 0.1 1"/></material>
    </visual>
    <collision name="knee_collision">
      <origin xyz="0 0 {-l1:.6g}"/>
      <geometry><sphere radius="{KNEE_SPHERE_RADIUS}"/></geometry>
{prox}    </collision>
  </link>
  <link name="shank">
{_inertial(leg.shank_mass, -leg.shank_com, leg.shank_inertia)}    <visual>
      <origin xyz="0 0 {-l2 / 2:.6g}"/>
      <geometry><cylinder radius="0.018" length="{l2:.6g}"/></geometry>
      <material name="shank"><color rgba="0.25 0.7 0.35 1"/></material>
    </visual>
  </link>
  <link name="foot">
    <visual>
      <geometry><sphere radius="{leg.foot_radius:.6g}"/></geometry>
      <material name="foot"><color rgba="0.8 0.15 0.15 1"/></material>
    </visual>
    <collision name="foot_collision">
      <geometry><sphere radius="{leg.foot_radius:.6g}"/></geometry>
{prox}    </collision>
  </link>
  <joint name="slider" type="prismatic">
    <parent link="world"/>
    <child link="base"/>
    <axis xyz="0 0 1"/>
    <limit lower="-10" upper="10" effort="0" velocity="100"/>
    <dynamics damping="{leg.slider_damping:.6g}"/>
  </joint>
  <joint name="hip" type="continuous">
    <parent link="base"/>
    <child link="thigh"/>
    <axis xyz="0 -1 0"/>
    <dynamics damping="{leg.hip_damping:.6g}"/>
  </joint>
  <joint name="knee" type="revolute">
    <parent link="thigh"/>
    <child link="shank"/>
    <origin xyz="0 0 {-l1:.6g}"/>
    <axis xyz="0 1 0"/>
    <limit lower="{leg.knee_lower_limit:.6g}" upper="{leg.knee_upper_limit:.6g}" effort="1e6"
           velocity="1e3"/>
    <dynamics damping="{leg.knee_damping:.6g}"/>
  </joint>
  <joint name="foot_weld" type="fixed">
    <parent link="shank"/>
    <child link="foot"/>
    <origin xyz="0 0 {-l2:.6g}"/>
  </joint>
  <transmission type="SimpleTransmission" name="knee_transmission">
    <actuator name="knee_actuator"/>
    <joint name="knee"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
</robot>
"""
