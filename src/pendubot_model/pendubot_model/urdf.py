"""The Pendubot as a URDF (ROS-free): links, masses and inertias from th1..th5.

th1..th5 do not fix the arm's masses, lengths and inertias; with the standard model

    th1 = m1 lc1^2 + m2 l1^2 + I1,  th2 = m2 lc2^2 + I2,  th3 = m2 l1 lc2,
    th4 = m1 lc1 + m2 l1,           th5 = m2 lc2

(lc: a link's centre of mass from its joint, I: its inertia about that centre, l1: the
distance between the two joint axes) they fix l1 = th3 / th5 = 0.1508 m, and leave one
free choice per link. `arm_geometry` makes these choices:

- the links are bars of the thesis's lengths (section 4.5): 14 in (`LINK1_LENGTH`) and
  8 in (`LINK2_LENGTH`); the elbow's axis sits on link 1 at l1 = th3 / th5 from the
  shoulder's, as th3 and th5 require (the thesis's 14 in is not that distance);
- link 2's centre of mass is the middle of its bar, lc2 = 4 in, so m2 = th5 / lc2 and
  I2 = th2 - th5 lc2;
- link 1's is midway between the axes, lc1 = l1 / 2, so m1 = (th4 - m2 l1) / lc1 and
  I1 = th1 - m1 lc1^2 - m2 l1^2.

th1..th5 then hold exactly, with both I positive. The unit of torque is the volt, as in
the whole model (docs/design.md): the masses are in kg if 1 V of command is 1 N m.

Frames (`urdf_text`): ``base_link`` is the fixed motor mount, z up; the arm moves in its
x-z plane. The revolute joints ``shoulder`` (``base_link`` -> ``link1``) and ``elbow``
(``link1`` -> ``link2``) are named as in ``joint_states``; their angle is q1 (link 1 from
the horizontal x axis, counter-clockwise seen from -y) and q2 (link 2 relative to link 1),
as in the model. Each link's frame has its x axis along the bar and its z axis along the
joint's axis. `joint_transforms` gives the frame transforms of q1, q2 that a viewer draws
the URDF with.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from pendubot_model.model import NOMINAL, PendubotParams

#: [m] one inch.
INCH = 0.0254
#: [m] the bars' lengths (thesis, section 4.5: 14 in and 8 in).
LINK1_LENGTH = 14 * INCH
LINK2_LENGTH = 8 * INCH
#: The frame names: the fixed base, then one per link.
BASE_FRAME, LINK1_FRAME, LINK2_FRAME = 'base_link', 'link1', 'link2'
#: (parent frame, child frame) of the joints ``shoulder`` and ``elbow``.
JOINT_FRAMES = {'shoulder': (BASE_FRAME, LINK1_FRAME), 'elbow': (LINK1_FRAME, LINK2_FRAME)}
#: An inertia about a bar's own axis (x) as a share of the one about its joint's axis.
_AXIAL_SHARE = 0.01
#: [rad] the joints' limits: none in the arm (both turn freely), 1000 rad (159 turns) in
#: the URDF, whose revolute joints need one.
JOINT_LIMIT = 1000.0
#: Roll of the shoulder frame on the base: its z axis (the joint axis) along world -y.
_SHOULDER_ROLL = math.pi / 2


@dataclass(frozen=True)
class ArmGeometry:
    """Lengths [m], masses [kg], inertias about the centres of mass [kg m^2] of the arm:
    ``axes``: l1, the elbow's axis from the shoulder's; ``lc1``, ``lc2``: each centre of
    mass from the link's joint; ``length1``, ``length2``: the bars' lengths."""

    axes: float
    length1: float
    length2: float
    lc1: float
    lc2: float
    m1: float
    m2: float
    i1: float
    i2: float

    def theta(self) -> tuple[float, float, float, float, float]:
        """th1..th5 of this arm (the module docstring's formulas)."""
        return (self.m1 * self.lc1 ** 2 + self.m2 * self.axes ** 2 + self.i1,
                self.m2 * self.lc2 ** 2 + self.i2,
                self.m2 * self.axes * self.lc2,
                self.m1 * self.lc1 + self.m2 * self.axes,
                self.m2 * self.lc2)


def arm_geometry(params: PendubotParams = NOMINAL) -> ArmGeometry:
    """The arm whose th1..th5 are ``params``' (the module docstring's choices); ValueError
    if those choices give a mass or an inertia that is not positive."""
    axes = params.th3 / params.th5
    lc2 = LINK2_LENGTH / 2
    m2 = params.th5 / lc2
    i2 = params.th2 - params.th5 * lc2
    lc1 = axes / 2
    m1 = (params.th4 - m2 * axes) / lc1
    i1 = params.th1 - m1 * lc1 ** 2 - m2 * axes ** 2
    arm = ArmGeometry(axes, LINK1_LENGTH, LINK2_LENGTH, lc1, lc2, m1, m2, i1, i2)
    bad = [f'{name} = {value:.4g}' for name, value in
           (('m1', m1), ('m2', m2), ('I1', i1), ('I2', i2)) if not value > 0.0]
    if bad:
        raise ValueError(f'th1..th5 {params.th1, params.th2, params.th3, params.th4, params.th5}'
                         f' give no physical arm with these links: {", ".join(bad)}')
    return arm


def _link(name: str, length: float, lc: float, mass: float, inertia: float, lift: float,
          colour: str) -> str:
    """A bar along x from its joint, ``lift`` [m] along the joint axis (z)."""
    ixx = inertia * _AXIAL_SHARE
    box = f'<box size="{length!r} 0.02 0.01"/>'
    at = f'<origin xyz="{length / 2!r} 0 {lift!r}" rpy="0 0 0"/>'
    return f"""  <link name="{name}">
    <inertial>
      <origin xyz="{lc!r} 0 0" rpy="0 0 0"/>
      <mass value="{mass!r}"/>
      <inertia ixx="{ixx!r}" ixy="0" ixz="0" iyy="{inertia!r}" iyz="0" izz="{inertia!r}"/>
    </inertial>
    <visual>
      {at}
      <geometry>{box}</geometry>
      <material name="{colour}"/>
    </visual>
    <collision>
      {at}
      <geometry>{box}</geometry>
    </collision>
  </link>
"""


def urdf_text(params: PendubotParams = NOMINAL) -> str:
    """The URDF of the arm of ``params`` (`arm_geometry`), as XML text."""
    arm = arm_geometry(params)
    turns = f'lower="{-JOINT_LIMIT!r}" upper="{JOINT_LIMIT!r}" velocity="1000"'
    return f"""<?xml version="1.0"?>
<robot name="pendubot">
  <material name="aluminium"><color rgba="0.75 0.77 0.8 1"/></material>
  <material name="blue"><color rgba="0.2 0.4 0.85 1"/></material>
  <material name="dark"><color rgba="0.2 0.2 0.2 1"/></material>
  <link name="{BASE_FRAME}">
    <visual>
      <origin xyz="0 0.05 0" rpy="{_SHOULDER_ROLL!r} 0 0"/>
      <geometry><cylinder radius="0.03" length="0.1"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
{_link(LINK1_FRAME, arm.length1, arm.lc1, arm.m1, arm.i1, 0.0, 'aluminium')}\
{_link(LINK2_FRAME, arm.length2, arm.lc2, arm.m2, arm.i2, 0.015, 'blue')}\
  <joint name="shoulder" type="revolute">
    <parent link="{BASE_FRAME}"/>
    <child link="{LINK1_FRAME}"/>
    <origin xyz="0 0 0" rpy="{_SHOULDER_ROLL!r} 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="{params.voltage_limit!r}" {turns}/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="{LINK1_FRAME}"/>
    <child link="{LINK2_FRAME}"/>
    <origin xyz="{arm.axes!r} 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="0" {turns}/>
  </joint>
</robot>
"""


#: A frame transform: (parent, child, translation (3,) [m], rotation as a unit quaternion
#: (4,) (x, y, z, w)).
Transform = tuple[str, str, tuple[float, float, float], tuple[float, float, float, float]]


def _quaternion(roll: float, yaw: float) -> tuple[float, float, float, float]:
    """The rotation Rx(roll) then Rz(yaw) about the rotated z (x, y, z, w)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cy, -sr * sy, cr * sy, cr * cy)


def joint_transforms(q1: float, q2: float, params: PendubotParams = NOMINAL
                     ) -> list[Transform]:
    """The frame transforms of the URDF's joints at q1, q2 [rad]: ``base_link`` -> ``link1``,
    ``link1`` -> ``link2``, each its joint's origin then the rotation by its angle."""
    arm = arm_geometry(params)
    shoulder, elbow = JOINT_FRAMES['shoulder'], JOINT_FRAMES['elbow']
    return [(*shoulder, (0.0, 0.0, 0.0), _quaternion(_SHOULDER_ROLL, q1)),
            (*elbow, (arm.axes, 0.0, 0.0), _quaternion(0.0, q2))]
