"""Hypothesis strategies of loop messages (``JointState`` as the encoders and the estimates),
for the tests that fuzz the nodes' handlers and the serialized message path."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from hypothesis import strategies as st
from sensor_msgs.msg import JointState

from pendubot_msgs_py.names import JOINT_NAMES

#: The sample period at 500 Hz [ns].
DT_NS = 2_000_000
#: Nanoseconds in a second.
NS = 1_000_000_000

any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
sane_float = st.floats(-4.0, 4.0, allow_nan=False)
#: Mostly right (so that accepted messages drive the state on), often wrong.
names = st.one_of(st.just(list(JOINT_NAMES)), st.just(list(JOINT_NAMES)),
                  st.sampled_from([['elbow', 'shoulder'], ['shoulder'], [],
                                   ['shoulder', 'elbow', 'wrist'], ['Shoulder', 'elbow']]),
                  st.lists(st.text(max_size=6), max_size=3))


big_float = st.floats(-2e6, 2e6)
#: Angles near hanging and near the balance target: the supervisor's phases need them.
poses = st.sampled_from([(-math.pi / 2, 0.0), (math.radians(75), math.radians(15))]).flatmap(
    lambda q: st.tuples(st.floats(q[0] - 0.05, q[0] + 0.05),
                        st.floats(q[1] - 0.05, q[1] + 0.05)).map(list))


def vectors(length: int) -> st.SearchStrategy[list[float]]:
    """Length-``length`` lists of plausible numbers mostly, anything at times."""
    return st.one_of(st.lists(sane_float, min_size=length, max_size=length),
                     poses if length == 2 else st.nothing(),
                     st.lists(st.floats(-0.2, 0.2), min_size=length, max_size=length),
                     st.lists(big_float, min_size=length, max_size=length),
                     st.lists(any_float, min_size=length, max_size=length),
                     st.lists(any_float, max_size=5))


#: How the stamp relates to the last accepted one: next sample, same, earlier, anything.
stamp_kinds = st.one_of(st.sampled_from(['next', 'next', 'next', 'same', 'back', 'zero']),
                        st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1)))


@st.composite
def joint_states(draw: st.DrawFn, encoders: bool) -> tuple[object, JointState]:
    msg = JointState()
    msg.name = draw(names)
    msg.position = draw(vectors(2))
    if encoders:
        msg.velocity = draw(st.one_of(st.just([]), vectors(2)))
        msg.effort = draw(st.one_of(st.lists(sane_float, min_size=2, max_size=2), vectors(2),
                                    st.tuples(st.floats(-2e3, 2e3), st.just(0.0)).map(list)))
    else:
        msg.velocity = draw(vectors(2))
        msg.effort = draw(st.one_of(st.just([]), vectors(2)))
    return draw(stamp_kinds), msg


def set_stamp(msg: JointState, kind: object, last_ns: int | None) -> None:
    base = 5 * NS if last_ns is None else last_ns
    if isinstance(kind, tuple):
        msg.header.stamp = Time()
        msg.header.stamp.sec, msg.header.stamp.nanosec = kind
        return
    stamp_ns = {'next': base + DT_NS, 'same': base, 'back': max(base - 7 * DT_NS, 0),
                'zero': 0}[kind]
    msg.header.stamp = Time(sec=stamp_ns // NS, nanosec=stamp_ns % NS)


def stamp_ns_of(msg: JointState) -> int | None:
    """The stamp if it is a valid time (nanosec < 1e9, not negative), else None."""
    s = msg.header.stamp
    ns = s.sec * NS + s.nanosec
    return ns if s.nanosec < NS and ns >= 0 else None
