"""Geometry of the live view's 3D scene: where the arm's links are (ROS-free, plain floats).

Angles as the model has them: q1 of link 1 from the horizontal, q2 of link 2 relative to
link 1, counter-clockwise, so hanging is (-pi/2, 0) and link 2 upright q1 + q2 = pi/2. The
arm swings in the x-z plane of the scene's frame (z up), the shoulder at the origin; the
estimate's arm is drawn beside the true one, shifted by `ESTIMATE_OFFSET` along y.
"""

from __future__ import annotations

import math

#: Drawing lengths of link 1 and link 2 [m], for display only (the model needs only its
#: lumped parameters).
LINK_LENGTHS = (0.2, 0.3)
#: [m] along y between the true arm and the estimate's arm.
ESTIMATE_OFFSET = 0.25
#: Frame of the scene (a fixed frame; no transforms needed).
SCENE_FRAME = 'pendubot'

Point = tuple[float, float, float]


def arm_points(q1: float, q2: float, y: float = 0.0,
               lengths: tuple[float, float] = LINK_LENGTHS) -> tuple[Point, Point, Point]:
    """Shoulder, elbow and tip (x, y, z) [m] of the arm at angles q1, q2 [rad]."""
    l1, l2 = lengths
    elbow = (l1 * math.cos(q1), y, l1 * math.sin(q1))
    a = q1 + q2
    tip = (elbow[0] + l2 * math.cos(a), y, elbow[2] + l2 * math.sin(a))
    return (0.0, y, 0.0), elbow, tip
