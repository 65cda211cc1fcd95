"""Round trips and rejections of the pendubot_msgs_py conversions."""

import math
import os
import subprocess
import sys

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np
import pytest
from rclpy.qos import HistoryPolicy, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pendubot_lab.rig.isolation import (
    claim_free_domain_id,
    localhost_only_env,
    release_domain_id,
)
from pendubot_msgs_py import (
    JOINT_NAMES,
    LOOP_QOS,
    MessageError,
    make_controller_state,
    make_encoders,
    make_joint_states,
    make_true_state,
    make_voltage,
    ns_to_stamp,
    parse_controller_state,
    parse_encoders,
    parse_joint_states,
    parse_true_state,
    parse_voltage,
    stamp_to_ns,
)
from pendubot_msgs_py.stamps import MAX_STAMP_NS

BIG_STAMP_NS = 1_700_000_000_123_456_789


# --- stamps -----------------------------------------------------------------------------------

@pytest.mark.parametrize('stamp_ns', [0, 1, 999_999_999, 1_000_000_000, BIG_STAMP_NS,
                                      MAX_STAMP_NS])
def test_stamp_round_trip_is_exact(stamp_ns):
    stamp = ns_to_stamp(stamp_ns)
    assert stamp_to_ns(stamp) == stamp_ns
    assert 0 <= stamp.nanosec < 1_000_000_000


def test_big_stamp_fields():
    stamp = ns_to_stamp(BIG_STAMP_NS)
    assert (stamp.sec, stamp.nanosec) == (1_700_000_000, 123_456_789)
    # a float round trip would not be exact at this magnitude: the integer path must be used
    assert int(float(BIG_STAMP_NS) * 1e-9 * 1e9) != BIG_STAMP_NS


@pytest.mark.parametrize('bad', [-1, MAX_STAMP_NS + 1])
def test_ns_to_stamp_rejects_out_of_range(bad):
    with pytest.raises(MessageError, match='outside'):
        ns_to_stamp(bad)


def test_ns_to_stamp_rejects_float():
    with pytest.raises(TypeError):
        ns_to_stamp(1.5e9)


# --- encoders ---------------------------------------------------------------------------------

def test_encoders_round_trip():
    msg = make_encoders(BIG_STAMP_NS, np.array([-math.pi / 2, 0.125]), 0.5299)
    assert list(msg.name) == list(JOINT_NAMES)
    assert list(msg.velocity) == []
    assert list(msg.effort) == [0.5299, 0.0]
    stamp_ns, q, voltage = parse_encoders(msg)
    assert stamp_ns == BIG_STAMP_NS
    assert q.dtype == np.float64 and q.shape == (2,)
    assert q.tolist() == [-math.pi / 2, 0.125]
    assert voltage == 0.5299


def test_make_encoders_rejects_wrong_shape():
    with pytest.raises(MessageError, match=r'shape \(2,\)'):
        make_encoders(0, [1.0, 2.0, 3.0], 0.0)


def good_encoders() -> JointState:
    return make_encoders(2_000_000, [0.1, 0.2], 1.0)


@pytest.mark.parametrize('mutate, reason', [
    (lambda m: setattr(m, 'name', ['elbow', 'shoulder']), 'in this order'),
    (lambda m: setattr(m, 'name', ['shoulder']), 'in this order'),
    (lambda m: setattr(m, 'name', ['joint1', 'joint2']), 'in this order'),
    (lambda m: setattr(m, 'position', [0.1]), 'position must have 2 elements, got 1'),
    (lambda m: setattr(m, 'position', [0.1, 0.2, 0.3]), 'position must have 2 elements'),
    (lambda m: setattr(m, 'effort', []), 'effort must have 2 elements, got 0'),
    (lambda m: setattr(m, 'velocity', [0.0]), 'velocity must be empty or have 2'),
    (lambda m: setattr(m, 'position', [float('nan'), 0.2]), 'position must be finite'),
    (lambda m: setattr(m, 'position', [0.1, float('inf')]), 'position must be finite'),
    (lambda m: setattr(m, 'effort', [float('nan'), 0.0]), 'applied voltage.*finite'),
    (lambda m: setattr(m.header, 'stamp', Time(sec=-1, nanosec=0)), 'must not be negative'),
    (lambda m: setattr(m.header, 'stamp', Time(sec=0, nanosec=1_000_000_000)), 'below 1e9'),
])
def test_parse_encoders_rejects(mutate, reason):
    msg = good_encoders()
    mutate(msg)
    with pytest.raises(MessageError, match=reason) as info:
        parse_encoders(msg)
    assert str(info.value).startswith('encoders')


def test_parse_encoders_accepts_unused_velocity_of_joint_length():
    msg = good_encoders()
    msg.velocity = [9.0, 9.0]
    assert parse_encoders(msg)[1].tolist() == [0.1, 0.2]


# --- joint_states / true_state ----------------------------------------------------------------

def test_joint_states_round_trip():
    x = np.array([1.3089969389957472, -0.5, 0.2617993877991494, 12.25])
    msg = make_joint_states(BIG_STAMP_NS, x)
    assert list(msg.position) == [x[0], x[2]]
    assert list(msg.velocity) == [x[1], x[3]]
    assert list(msg.effort) == []
    stamp_ns, parsed = parse_joint_states(msg)
    assert stamp_ns == BIG_STAMP_NS
    assert parsed.dtype == np.float64 and parsed.shape == (4,)
    assert np.array_equal(parsed, x)


def test_true_state_shares_the_layout():
    x = [0.1, 0.2, 0.3, 0.4]
    msg = make_true_state(7, x)
    assert msg == make_joint_states(7, x)
    stamp_ns, parsed = parse_true_state(msg)
    assert stamp_ns == 7 and parsed.tolist() == x


def test_make_joint_states_rejects_wrong_shape():
    with pytest.raises(MessageError, match=r'shape \(4,\)'):
        make_joint_states(0, [0.0, 0.0])
    with pytest.raises(MessageError, match=r'shape \(4,\)'):
        make_joint_states(0, np.zeros((2, 2)))


def good_joint_states() -> JointState:
    return make_joint_states(2_000_000, [0.1, 0.2, 0.3, 0.4])


@pytest.mark.parametrize('mutate, reason', [
    (lambda m: setattr(m, 'name', ['elbow', 'shoulder']), 'in this order'),
    (lambda m: setattr(m, 'name', []), 'in this order'),
    (lambda m: setattr(m, 'position', []), 'position must have 2 elements, got 0'),
    (lambda m: setattr(m, 'velocity', [0.2]), 'velocity must have 2 elements, got 1'),
    (lambda m: setattr(m, 'effort', [0.0]), 'effort must be empty or have 2'),
    (lambda m: setattr(m, 'position', [0.1, float('-inf')]), 'position must be finite'),
    (lambda m: setattr(m, 'velocity', [float('nan'), 0.4]), 'velocity must be finite'),
    (lambda m: setattr(m.header, 'stamp', Time(sec=-5, nanosec=3)), 'must not be negative'),
])
def test_parse_joint_states_rejects(mutate, reason):
    msg = good_joint_states()
    mutate(msg)
    with pytest.raises(MessageError, match=reason) as info:
        parse_joint_states(msg)
    assert str(info.value).startswith('joint_states')
    with pytest.raises(MessageError, match=reason) as info:
        parse_true_state(msg)
    assert str(info.value).startswith('true_state')


# --- motor_voltage ----------------------------------------------------------------------------

@pytest.mark.parametrize('voltage', [0.0, -2.75, 0.1 + 0.2, 10.0])
def test_voltage_round_trip(voltage):
    msg = make_voltage(voltage)
    assert isinstance(msg, Float64)
    assert parse_voltage(msg) == voltage


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), -float('inf')])
def test_parse_voltage_rejects_non_finite(bad):
    with pytest.raises(MessageError, match='motor_voltage data must be finite'):
        parse_voltage(Float64(data=bad))


# --- controller_state -------------------------------------------------------------------------

def test_controller_state_round_trip_is_exact():
    msg = make_controller_state(
        BIG_STAMP_NS, 'balance', 'conditional', u_law=0.1 + 0.2, voltage=1.0 / 3.0,
        disturbance=0.25, sigma=-1e-300, zeta=float('nan'),
    )
    assert isinstance(msg, DiagnosticStatus)
    assert msg.name == 'pendubot_controller'
    assert msg.message == 'balance'
    state = parse_controller_state(msg)
    assert state['stamp_ns'] == BIG_STAMP_NS
    assert (state['phase'], state['mode']) == ('balance', 'conditional')
    assert state['u_law'] == 0.1 + 0.2
    assert state['voltage'] == 1.0 / 3.0
    assert state['disturbance'] == 0.25
    assert state['sigma'] == -1e-300
    assert math.isnan(state['zeta'])
    assert state['level'] == DiagnosticStatus.OK


def test_controller_state_keeps_extra_keys():
    msg = make_controller_state(0, 'swing_up', 'none', 1.0, 1.0, 0.0)
    msg.values.append(KeyValue(key='energy', value='0.5'))
    state = parse_controller_state(msg)
    assert state['energy'] == '0.5'
    assert math.isnan(state['sigma']) and math.isnan(state['zeta'])


def _with_value(key: str, value: str | None) -> DiagnosticStatus:
    msg = make_controller_state(1, 'balance', 'integral', 0.5, 0.5, 0.0, zeta=0.01)
    msg.values = [kv for kv in msg.values if kv.key != key]
    if value is not None:
        msg.values.append(KeyValue(key=key, value=value))
    return msg


@pytest.mark.parametrize('key, value, reason', [
    ('u_law', None, r"lacks the keys \['u_law'\]"),
    ('stamp_ns', '-1', 'must not be negative'),
    ('stamp_ns', '1.5', 'stamp_ns must be an integer'),
    ('voltage', 'nan', 'voltage must be finite'),
    ('disturbance', 'inf', 'disturbance must be finite'),
    ('sigma', 'abc', 'sigma must be a float'),
    ('phase', 'swing_up', 'differs from phase'),
])
def test_parse_controller_state_rejects(key, value, reason):
    with pytest.raises(MessageError, match=reason):
        parse_controller_state(_with_value(key, value))


def test_parse_controller_state_rejects_duplicate_key():
    msg = make_controller_state(1, 'balance', 'integral', 0.5, 0.5, 0.0)
    msg.values.append(KeyValue(key='mode', value='none'))
    with pytest.raises(MessageError, match="key 'mode' twice"):
        parse_controller_state(msg)


def test_make_controller_state_rejects_negative_stamp():
    with pytest.raises(MessageError, match='must not be negative'):
        make_controller_state(-1, 'balance', 'none', 0.0, 0.0, 0.0)


# --- QoS and isolation ------------------------------------------------------------------------

def test_loop_qos_is_reliable_keep_last():
    assert LOOP_QOS.reliability == ReliabilityPolicy.RELIABLE
    assert LOOP_QOS.history == HistoryPolicy.KEEP_LAST
    assert LOOP_QOS.depth >= 1


def test_localhost_only_env():
    env = localhost_only_env(42, base={'PATH': '/bin'})
    assert env == {'PATH': '/bin', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                   'ROS_DOMAIN_ID': '42'}
    kept = localhost_only_env(None, base={'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
    assert kept == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    with pytest.raises(ValueError, match='0..232'):
        localhost_only_env(500)


@pytest.mark.graph
def test_claimed_domain_ids_are_distinct_and_stable(tmp_path):
    first = claim_free_domain_id(tmp_path)
    assert claim_free_domain_id(tmp_path) == first  # same process, same id
    other = subprocess.run(
        [sys.executable, '-c', 'import sys; from pendubot_lab.rig.isolation import '
         'claim_free_domain_id; print(claim_free_domain_id(sys.argv[1]))', str(tmp_path)],
        capture_output=True, text=True, check=True,
    )
    assert 1 <= int(other.stdout) <= 100
    assert int(other.stdout) != first  # held by this process while the child runs
    release_domain_id(tmp_path)
    again = subprocess.run(
        [sys.executable, '-c', 'import sys; from pendubot_lab.rig.isolation import '
         'claim_free_domain_id; print(claim_free_domain_id(sys.argv[1]))', str(tmp_path)],
        capture_output=True, text=True, check=True,
    )
    assert int(again.stdout) == first  # released, and the child's lock died with it


def test_session_runs_on_its_claimed_domain():
    assert os.environ['ROS_DOMAIN_ID'] == str(claim_free_domain_id())
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
