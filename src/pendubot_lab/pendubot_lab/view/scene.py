"""The live view's 3D scene: where the arm's links are (ROS-free, plain floats), and the
arm as a foxglove scene entity.

Angles as the model has them: q1 of link 1 from the horizontal, q2 of link 2 relative to
link 1, counter-clockwise, so hanging is (-pi/2, 0) and link 2 upright q1 + q2 = pi/2. The
arm swings in the x-z plane of the scene's frame (z up), the shoulder at the origin; the
estimate's arm is drawn beside the true one, shifted by `ESTIMATE_OFFSET` along y.

The arm of the URDF (``robot_description``, pendubot_model.urdf) is drawn by Foxglove's 3D
panel itself from the frame transforms `arm_transforms` gives for the estimate's angles (as
robot_state_publisher derives them from ``joint_states``): its ``base_link`` hangs in the
scene's frame at `URDF_OFFSET` along y, on the other side of the true arm.
"""

from __future__ import annotations

import math

from foxglove.messages import (
    Color,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    TextPrimitive,
    Timestamp,
    Vector3,
)

from pendubot_model.urdf import BASE_FRAME, joint_transforms

#: Drawing lengths of link 1 and link 2 [m], for display only (the model needs only its
#: lumped parameters).
LINK_LENGTHS = (0.2, 0.3)
#: [m] along y between the true arm and the estimate's arm.
ESTIMATE_OFFSET = 0.25
#: Frame of the scene (a fixed frame; no transforms needed).
SCENE_FRAME = 'pendubot'
#: [m] along y from the scene's frame to the URDF's ``base_link``.
URDF_OFFSET = -ESTIMATE_OFFSET

#: Colours of the true arm and of the estimate's.
TRUE_COLOR = Color(r=0.15, g=0.45, b=0.95, a=1.0)
ESTIMATE_COLOR = Color(r=0.95, g=0.55, b=0.1, a=0.8)

Point = tuple[float, float, float]


def arm_points(q1: float, q2: float, y: float = 0.0,
               lengths: tuple[float, float] = LINK_LENGTHS) -> tuple[Point, Point, Point]:
    """Shoulder, elbow and tip (x, y, z) [m] of the arm at angles q1, q2 [rad]."""
    l1, l2 = lengths
    elbow = (l1 * math.cos(q1), y, l1 * math.sin(q1))
    a = q1 + q2
    tip = (elbow[0] + l2 * math.cos(a), y, elbow[2] + l2 * math.sin(a))
    return (0.0, y, 0.0), elbow, tip


def arm_entity(entity_id: str, label: str, stamp_ns: int, q1: float, q2: float, y: float,
               color: Color) -> SceneEntity:
    """The arm at (q1, q2) [rad] as a scene entity: a line through shoulder, elbow, tip."""
    points = [Point3(x=p[0], y=p[1], z=p[2]) for p in arm_points(q1, q2, y)]
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    label_pose = Pose(position=Vector3(x=0.0, y=y, z=-0.1))
    return SceneEntity(
        timestamp=Timestamp(sec=sec, nsec=nsec), frame_id=SCENE_FRAME, id=entity_id,
        lines=[LinePrimitive(thickness=0.02, points=points, color=color)],
        texts=[TextPrimitive(pose=label_pose, billboard=True, font_size=0.04, color=color,
                             text=label)])


def arm_transforms(stamp_ns: int, q1: float, q2: float) -> FrameTransforms:
    """The frame transforms of the URDF's arm at (q1, q2) [rad]: the scene's frame ->
    ``base_link`` (fixed), ``base_link`` -> ``link1`` (shoulder), ``link1`` -> ``link2``
    (elbow)."""
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    stamp = Timestamp(sec=sec, nsec=nsec)
    frames = [(SCENE_FRAME, BASE_FRAME, (0.0, URDF_OFFSET, 0.0), (0.0, 0.0, 0.0, 1.0)),
              *joint_transforms(q1, q2)]
    return FrameTransforms(transforms=[
        FrameTransform(timestamp=stamp, parent_frame_id=parent, child_frame_id=child,
                       translation=Vector3(x=t[0], y=t[1], z=t[2]),
                       rotation=Quaternion(x=r[0], y=r[1], z=r[2], w=r[3]))
        for parent, child, t, r in frames])
