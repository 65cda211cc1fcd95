"""A student's rig: the lab's rig with hidden differences, drawn from the student's id and a
course secret.

A real rig differs from its datasheet: its link parameters are not quite the identified
ones, its joints have friction, its encoders were zeroed wherever the code disks sat at
power-up. A student's rig here is the nominal rig with such differences, the same every
time for the same student and secret, and another for another student:

- th1..th5 each scaled by a factor in [1 - TH_SPREAD, 1 + TH_SPREAD];
- viscous friction per joint [V s/rad] and Coulomb friction per joint [V], in
  `VISCOUS_RANGE` and `COULOMB_RANGE` (shoulder, elbow);
- encoder zero offsets of up to `ZERO_OFFSET_COUNTS` counts per joint;
- an amplifier lag [s] in `AMPLIFIER_LAG_RANGE` (a rig option; 0 when not drawn);
- the student's own balance target q1 [rad], in [60, 100] deg.

The values are drawn with HMAC-SHA256 of the secret over the student id and the value's
name: plain bytes to floats, the same on every machine. This is not a security boundary
(the code is open, and anyone with the secret can draw every rig): it withholds what a
real rig's datasheet withholds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import hashlib
import hmac
import math
import re

from pendubot_lab.loop.closed_loop import LoopConfig
from pendubot_model.model import NOMINAL, PendubotParams
from pendubot_model.run_defaults import ENCODER_COUNTS_PER_REV

#: The course secret of the documented demo (every student's rig is public with it).
DEMO_SECRET = 'pendubot-lab-demo'
#: The environment variable an instructor may set instead of ``--course-secret``.
SECRET_ENV = 'PENDUBOT_COURSE_SECRET'
#: A student id: letters, digits, ``-``, ``_`` and ``.``, at least one.
STUDENT_ID = re.compile(r'[A-Za-z0-9._-]+')
#: Relative spread of each true th_i around the nominal value.
TH_SPREAD = 0.08
#: [V s/rad] viscous friction, per joint (shoulder, elbow): (low, high).
VISCOUS_RANGE = ((0.005, 0.03), (0.0005, 0.003))
#: [V] Coulomb friction, per joint (shoulder, elbow): (low, high).
COULOMB_RANGE = ((0.01, 0.06), (0.001, 0.005))
#: Encoder zero offsets are within +/- this many counts.
ZERO_OFFSET_COUNTS = 1.5
#: [s] the amplifier's first-order lag, when the rig has one.
AMPLIFIER_LAG_RANGE = (0.001, 0.004)
#: [rad] the student's balance target q1.
TARGET_Q1_RANGE = (math.radians(60.0), math.radians(100.0))


def check_student_id(student: str) -> str:
    """``student`` if it is a valid student id; ValueError naming it otherwise."""
    if not isinstance(student, str) or not STUDENT_ID.fullmatch(student):
        raise ValueError(f'student id {student!r}: use letters, digits, "-", "_" and "." '
                         '(at least one)')
    return student


def course_secret(explicit: str | None, environ: Mapping[str, str]) -> str:
    """The course secret: ``explicit`` if given, else ``environ[SECRET_ENV]``, else the demo
    secret. ValueError for an empty one."""
    secret = explicit if explicit is not None else environ.get(SECRET_ENV, DEMO_SECRET)
    if not secret:
        raise ValueError('the course secret is empty')
    return secret


@dataclass(frozen=True)
class StudentRig:
    """One student's rig (all hidden from the student).

    th_scale: (5,) true th_i over nominal; viscous, coulomb: (2,) per joint (shoulder,
    elbow) [V s/rad], [V]; encoder_zero_offset: (2,) [rad], the angle read as zero counts
    is the start angle plus this; amplifier_time_constant [s] (0: none); target_q1: the
    student's balance target [rad].
    """

    student: str
    th_scale: tuple[float, float, float, float, float]
    viscous: tuple[float, float]
    coulomb: tuple[float, float]
    encoder_zero_offset: tuple[float, float]
    amplifier_time_constant: float
    target_q1: float

    def params(self) -> PendubotParams:
        """The true arm: nominal th_i scaled, with this rig's friction (what an
        identification should find)."""
        return NOMINAL.scaled(self.th_scale).with_changes(viscous=self.viscous,
                                                           coulomb=self.coulomb)

    def rig_settings(self) -> dict[str, object]:
        """The rig settings by their `RigSettings` / sim parameter names."""
        return {'th_scale': self.th_scale, 'viscous': self.viscous, 'coulomb': self.coulomb,
                'amplifier_time_constant': self.amplifier_time_constant}


class _Draw:
    """Uniform numbers in [0, 1) from HMAC-SHA256(secret, student, name, index)."""

    def __init__(self, secret: str, student: str) -> None:
        self._key = secret.encode()
        self._student = student.encode()

    def uniform(self, name: str, low: float, high: float, index: int = 0) -> float:
        message = b'\0'.join((self._student, name.encode(), str(index).encode()))
        digest = hmac.new(self._key, message, hashlib.sha256).digest()
        return low + (high - low) * int.from_bytes(digest[:8], 'big') / 2.0**64


def student_rig(student: str, secret: str, amplifier_lag: bool = False) -> StudentRig:
    """The rig of ``student`` under the course ``secret`` (ValueError for a bad id or an
    empty secret); with ``amplifier_lag`` it has a lag in `AMPLIFIER_LAG_RANGE`."""
    check_student_id(student)
    if not secret:
        raise ValueError('the course secret is empty')
    draw = _Draw(secret, student)
    count = 2.0 * math.pi / ENCODER_COUNTS_PER_REV

    def per_joint(name: str, ranges: tuple[tuple[float, float], ...]) -> tuple[float, float]:
        return draw.uniform(name, *ranges[0], 0), draw.uniform(name, *ranges[1], 1)

    th = [draw.uniform('th_scale', 1.0 - TH_SPREAD, 1.0 + TH_SPREAD, i) for i in range(5)]
    zero = per_joint('encoder_zero', ((-ZERO_OFFSET_COUNTS, ZERO_OFFSET_COUNTS),) * 2)
    lag = draw.uniform('amplifier_lag', *AMPLIFIER_LAG_RANGE) if amplifier_lag else 0.0
    return StudentRig(student, (th[0], th[1], th[2], th[3], th[4]),
                      per_joint('viscous', VISCOUS_RANGE), per_joint('coulomb', COULOMB_RANGE),
                      (count * zero[0], count * zero[1]), lag,
                      draw.uniform('target_q1', *TARGET_Q1_RANGE))


def rig_loop_config(rig: StudentRig, base: LoopConfig) -> LoopConfig:
    """``base`` run on the student's rig: its th_scale, friction, amplifier lag and encoder
    zeros (added to base's); the balance target stays base's."""
    offset = (base.encoder_zero_offset[0] + rig.encoder_zero_offset[0],
              base.encoder_zero_offset[1] + rig.encoder_zero_offset[1])
    return base.with_changes(**rig.rig_settings(), encoder_zero_offset=offset)
