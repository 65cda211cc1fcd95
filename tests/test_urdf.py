"""The URDF of the Pendubot: it parses, its joints are named as in joint_states, its bars
are the thesis's 14 in and 8 in, and the arm it describes is the model's: its kinetic and
potential energy, computed from the URDF's own numbers alone (forward kinematics of its
joint origins and axes, its masses, centres of mass and inertias), are the model's
1/2 qdot^T D(q) qdot and the potential whose gradient is g(q), at any q and qdot."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from pendubot_model.model import NOMINAL, gravity_vector, mass_matrix
from pendubot_model.urdf import arm_geometry, joint_transforms, urdf_text
from pendubot_msgs_py.names import JOINT_NAMES

pytestmark = pytest.mark.unit

INCH = 0.0254


def floats(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split()])


def rotation(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: the rotation by angle about the unit axis."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


class Urdf:
    """The arm as the URDF text says it is."""

    def __init__(self, text: str) -> None:
        robot = ET.fromstring(text)
        self.joints = {j.get('name'): j for j in robot.findall('joint')}
        self.links = {link.get('name'): link for link in robot.findall('link')}

    def chain(self, q: dict[str, float]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """link -> (R (3, 3), p (3,)) in the root's frame at joint angles q."""
        children = {j.find('child').get('link') for j in self.joints.values()}
        root = next(name for name in self.links if name not in children)
        poses = {root: (np.eye(3), np.zeros(3))}
        while len(poses) < len(self.links):
            for name, joint in self.joints.items():
                parent, child = joint.find('parent').get('link'), joint.find('child').get('link')
                if parent in poses and child not in poses:
                    origin = joint.find('origin')
                    r0, p0 = poses[parent]
                    r = r0 @ rotation(floats(origin.get('rpy')))
                    axis = floats(joint.find('axis').get('xyz'))
                    poses[child] = (r @ about(axis, q[name]), p0 + r0 @ floats(origin.get('xyz')))
        return poses

    def energies(self, q: np.ndarray, qdot: np.ndarray, g0: float) -> tuple[float, float]:
        """(kinetic, potential) energy at q, qdot: (2,) [shoulder, elbow] [J]."""
        names = ('shoulder', 'elbow')

        def com_poses(qq: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
            out = {}
            for link, (r, p) in self.chain(dict(zip(names, qq, strict=True))).items():
                inertial = self.links[link].find('inertial')
                if inertial is not None:
                    out[link] = (r, p + r @ floats(inertial.find('origin').get('xyz')))
            return out

        h = 1e-6
        now = com_poses(q)
        later = com_poses(q + h * qdot)
        kinetic = potential = 0.0
        for link, (r, c) in now.items():
            inertial = self.links[link].find('inertial')
            m = float(inertial.find('mass').get('value'))
            i = inertial.find('inertia')
            tensor = np.array([[float(i.get('i' + min(a + b, b + a))) for b in 'xyz']
                               for a in 'xyz'])
            r2, c2 = later[link]
            v = (c2 - c) / h
            w_hat = (r2 - r) / h @ r.T
            w = np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])
            kinetic += 0.5 * m * v @ v + 0.5 * w @ (r @ tensor @ r.T) @ w
            potential += m * g0 * c[2]
        return kinetic, potential


@pytest.fixture(scope='module')
def urdf() -> Urdf:
    return Urdf(urdf_text())


def test_the_urdf_parses_with_revolute_joints_named_as_in_joint_states(urdf: Urdf) -> None:
    assert tuple(urdf.joints) == JOINT_NAMES
    for joint in urdf.joints.values():
        assert joint.get('type') == 'revolute'
        assert np.allclose(floats(joint.find('axis').get('xyz')), (0, 0, 1))
    assert {'base_link', 'link1', 'link2'} <= set(urdf.links)


def test_its_bars_are_14_in_and_8_in_and_the_elbow_is_where_th3_and_th5_put_it(
        urdf: Urdf) -> None:
    lengths = [floats(urdf.links[n].find('visual/geometry/box').get('size'))[0]
               for n in ('link1', 'link2')]
    assert lengths == pytest.approx([14 * INCH, 8 * INCH], rel=1e-12)
    elbow = floats(urdf.joints['elbow'].find('origin').get('xyz'))
    assert elbow == pytest.approx([NOMINAL.th3 / NOMINAL.th5, 0, 0], rel=1e-12)


@pytest.mark.parametrize('seed', range(5))
def test_the_urdf_arm_has_the_models_kinetic_and_potential_energy(urdf: Urdf, seed: int
                                                                    ) -> None:
    rng = np.random.default_rng(seed)
    q, qdot = rng.uniform(-math.pi, math.pi, 2), rng.uniform(-5, 5, 2)
    kinetic, potential = urdf.energies(q, qdot, NOMINAL.g0)
    assert kinetic == pytest.approx(0.5 * qdot @ mass_matrix(*q) @ qdot, rel=1e-5)
    # g(q) is the gradient of the potential
    h = 1e-6
    grad = [(urdf.energies(q + h * e, qdot, NOMINAL.g0)[1]
             - urdf.energies(q - h * e, qdot, NOMINAL.g0)[1]) / (2 * h) for e in np.eye(2)]
    assert grad == pytest.approx(gravity_vector(*q), rel=1e-5, abs=1e-7)
    assert potential == pytest.approx(NOMINAL.g0 * (NOMINAL.th4 * math.sin(q[0])
                                                    + NOMINAL.th5 * math.sin(q[0] + q[1])))


def test_masses_and_inertias_about_the_centres_are_positive_and_give_th1_to_th5() -> None:
    arm = arm_geometry()
    assert min(arm.m1, arm.m2, arm.i1, arm.i2) > 0
    assert arm.theta() == pytest.approx(
        (NOMINAL.th1, NOMINAL.th2, NOMINAL.th3, NOMINAL.th4, NOMINAL.th5), rel=1e-12)


def test_an_arm_with_no_physical_links_is_refused_naming_what_is_not_positive() -> None:
    with pytest.raises(ValueError, match='I1'):
        arm_geometry(NOMINAL.with_changes(th1=0.01))


def test_the_joint_transforms_put_the_links_where_the_urdf_chain_does(urdf: Urdf) -> None:
    q1, q2 = 0.7, -1.9
    poses = urdf.chain({'shoulder': q1, 'elbow': q2})
    (_, _, t1, quat1), (_, _, t2, quat2) = joint_transforms(q1, q2)

    def matrix(quat: tuple[float, ...]) -> np.ndarray:
        x, y, z, w = quat
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])

    r1, p1 = matrix(quat1), np.array(t1)
    r2, p2 = r1 @ matrix(quat2), p1 + r1 @ np.array(t2)
    assert np.allclose(r1, poses['link1'][0]) and np.allclose(p1, poses['link1'][1])
    assert np.allclose(r2, poses['link2'][0]) and np.allclose(p2, poses['link2'][1])
    hanging = joint_transforms(-math.pi / 2, 0.0)
    assert np.allclose(matrix(hanging[0][3]) @ (1, 0, 0), (0, 0, -1))  # link 1 straight down
