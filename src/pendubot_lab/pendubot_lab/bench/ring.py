"""Ring benchmark: the transport's own limit for the lockstep loop.

Three bare processes mirror the real graph with no computation:

    sim --encoders (JointState)--> observer --joint_states (JointState)--> controller
     ^                                                                        |
     +--------------------------motor_voltage (Float64)-----------------------+

The sim sends step ``k + 1`` only after the answer to step ``k`` arrived (lockstep), so the
steps per second measured here bound what a lockstep run of the real graph on the same
message path can reach. Messages are built and parsed with ``pendubot_msgs_py.conversions``
(message objects).
The step index travels in ``position[0]`` and comes back as the voltage, so the sim can tell
a fresh answer from a stale one. With ``--clock`` the ring follows the whole lockstep
protocol: the sim also publishes ``/clock`` after each ``encoders`` message and the other two
run on it (``use_sim_time``), as the graph's observer and controller do. With ``--wire``
the roles take and send serialized bytes with ``pendubot_msgs_py.wire`` (raw subscriptions),
the message path of the lab's nodes, instead of message objects. If no answer
arrives within ``--retry-timeout`` the sim sends step ``k`` again and counts a retry (a lost
message, possible with best effort).

Run as ``python -m pendubot_lab.bench.ring --role {sim,observer,controller} ...``;
``bench.py ring`` starts the three roles for every executor/QoS combination and reports.
The sim prints one JSON line.
"""

import argparse
import itertools
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from pendubot_lab.rig.isolation import claim_free_domain_id, localhost_only_env
from pendubot_lab.rig.launcher import start_child
from pendubot_msgs_py.conversions import (
    make_encoders,
    make_joint_states,
    make_voltage,
    parse_encoders,
    parse_joint_states,
    parse_voltage,
)
from pendubot_msgs_py.names import (
    CLOCK_TOPIC,
    ENCODERS_TOPIC,
    JOINT_STATES_TOPIC,
    MOTOR_VOLTAGE_TOPIC,
)
from pendubot_msgs_py.node_tools import make_executor
from pendubot_msgs_py.qos import LOOP_DEPTH
from pendubot_msgs_py.stamps import ns_to_stamp
from pendubot_msgs_py.wire import (
    decode_encoders,
    decode_joint_states,
    decode_voltage,
    encode_clock,
    encode_encoders,
    encode_joint_states,
    encode_voltage,
)

EXECUTORS = ('single', 'events')
RELIABILITIES = ('reliable', 'best_effort')
SAMPLE_PERIOD_NS = 2_000_000  # stamps as at 500 Hz; only for realism, nothing reads them


def ring_qos(depth: int, reliability: str) -> QoSProfile:
    """Keep-last QoS of ``depth`` with ``reliability`` ``'reliable'`` or ``'best_effort'``."""
    policy = {
        'reliable': ReliabilityPolicy.RELIABLE, 'best_effort': ReliabilityPolicy.BEST_EFFORT,
    }[reliability]
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=policy)


class RingObserver(Node):
    """Answers every ``encoders`` message with one ``joint_states`` message."""

    def __init__(self, qos: QoSProfile, context: Context, sim_time: bool = False,
                 wire: bool = False) -> None:
        super().__init__('ring_observer', context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=sim_time)])
        self._pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, qos)
        self.create_subscription(JointState, ENCODERS_TOPIC,
                                 self._on_bytes if wire else self._on_encoders, qos, raw=wire)

    def _on_encoders(self, msg: JointState) -> None:
        stamp_ns, q, _ = parse_encoders(msg)
        self._pub.publish(make_joint_states(stamp_ns, (q[0], 0.0, q[1], 0.0)))

    def _on_bytes(self, data: bytes) -> None:
        stamp_ns, q, _ = decode_encoders(data)
        self._pub.publish(encode_joint_states(stamp_ns, (q[0], 0.0, q[1], 0.0)))


class RingController(Node):
    """Answers every ``joint_states`` message with one ``motor_voltage`` message."""

    def __init__(self, qos: QoSProfile, context: Context, sim_time: bool = False,
                 wire: bool = False) -> None:
        super().__init__('ring_controller', context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=sim_time)])
        self._pub = self.create_publisher(Float64, MOTOR_VOLTAGE_TOPIC, qos)
        self.create_subscription(JointState, JOINT_STATES_TOPIC,
                                 self._on_bytes if wire else self._on_joint_states, qos,
                                 raw=wire)

    def _on_joint_states(self, msg: JointState) -> None:
        _, x = parse_joint_states(msg)
        self._pub.publish(make_voltage(x[0]))  # echo the step index

    def _on_bytes(self, data: bytes) -> None:
        _, x = decode_joint_states(data)
        self._pub.publish(encode_voltage(x[0]))


class RingSim(Node):
    """Drives the ring in lockstep and times ``steps`` round trips after ``warmup`` ones."""

    def __init__(
        self, qos: QoSProfile, context: Context, steps: int, warmup: int, retry_timeout: float,
        clock: bool = False, wire: bool = False,
    ) -> None:
        super().__init__('ring_sim', context=context)
        self.done = Future()
        self._total = warmup + steps
        self._warmup = warmup
        self._retry_timeout_ns = int(retry_timeout * 1e9)
        self._k = -1  # step in flight; -1 before the first send
        self._sent_ns = 0
        self._t_created_ns = time.perf_counter_ns()
        self._t_first_send_ns = 0
        self._t_start_ns = 0
        self._round_trips_ns: list[int] = []
        self.retries = 0
        self.stale = 0
        self._pub = self.create_publisher(JointState, ENCODERS_TOPIC, qos)
        self._clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, 10) if clock else None
        self._wire = wire
        self._sub = self.create_subscription(Float64, MOTOR_VOLTAGE_TOPIC, self._on_voltage, qos,
                                             raw=wire)
        self.create_timer(0.02, self._supervise)

    def _send(self, k: int) -> None:
        self._k = k
        self._sent_ns = time.perf_counter_ns()
        stamp_ns = k * SAMPLE_PERIOD_NS
        if self._wire:
            self._pub.publish(encode_encoders(stamp_ns, (float(k), 0.0), 0.0))
        else:
            self._pub.publish(make_encoders(stamp_ns, (float(k), 0.0), 0.0))
        if self._clock_pub is not None:
            self._clock_pub.publish(encode_clock(stamp_ns) if self._wire
                                    else Clock(clock=ns_to_stamp(stamp_ns)))

    def _supervise(self) -> None:
        """Start once both loop ends are matched; resend a step whose answer was lost."""
        if self.done.done():
            return
        if self._k < 0:
            self._start_if_matched()
        elif time.perf_counter_ns() - self._sent_ns > self._retry_timeout_ns:
            self.retries += self._k >= self._warmup
            self._send(self._k)

    def _start_if_matched(self) -> None:
        """Send step 0 once both loop ends are matched."""
        if self._pub.get_subscription_count() > 0 and self._sub.get_publisher_count() > 0:
            self._t_first_send_ns = time.perf_counter_ns()
            self._send(0)

    def _on_voltage(self, msg: Float64 | bytes) -> None:
        now_ns = time.perf_counter_ns()
        voltage = decode_voltage(msg) if self._wire else parse_voltage(msg)
        if self._k < 0 or voltage != float(self._k) or self.done.done():
            self.stale += 1
            return
        k = self._k
        if k == self._warmup:
            self._t_start_ns = self._sent_ns
        if k >= self._warmup:
            self._round_trips_ns.append(now_ns - self._sent_ns)
        if k + 1 == self._total:
            self.done.set_result(now_ns)
        else:
            self._send(k + 1)

    def result(self) -> dict:
        """Summary of the timed steps (call once ``done`` is complete)."""
        elapsed_s = (self.done.result() - self._t_start_ns) * 1e-9
        trips_us = sorted(t * 1e-3 for t in self._round_trips_ns)
        return {
            'completed': True,
            'steps': len(trips_us),
            'seconds': elapsed_s,
            'steps_per_s': len(trips_us) / elapsed_s,
            'round_trip_us_median': statistics.median(trips_us),
            'round_trip_us_p99': trips_us[min(len(trips_us) - 1, int(0.99 * len(trips_us)))],
            'round_trip_us_max': trips_us[-1],
            'retries': self.retries,
            'stale': self.stale,
            'matched_after_s': (self._t_first_send_ns - self._t_created_ns) * 1e-9,
            'warmup_s': (self._t_start_ns - self._t_first_send_ns) * 1e-9,
        }


def spin_forever(executor, context: Context, period: float = 1.0) -> None:
    """Spin until the context shuts down (Ctrl-C, SIGTERM).

    The EventsExecutor of the rclpy 7.1.6 wheels busy-loops without dispatching anything
    and ignores SIGINT when spun without a timeout (``spin()``, ``spin_once()``, and thus
    ``rclpy.spin``); spinning with a timeout works, so it is spun in slices of ``period`` s.
    ``SingleThreadedExecutor.spin`` is used as is (it is what ``rclpy.spin`` runs).
    """
    if isinstance(executor, SingleThreadedExecutor):
        executor.spin()
        return
    while context.ok():
        executor.spin_until_future_complete(Future(), timeout_sec=period)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--role', choices=('sim', 'observer', 'controller'), required=True)
    parser.add_argument('--executor', choices=EXECUTORS, default='single')
    parser.add_argument('--depth', type=int, default=10)
    parser.add_argument('--reliability', choices=RELIABILITIES, default='reliable')
    parser.add_argument('--steps', type=int, default=5000, help='timed steps (sim)')
    parser.add_argument('--warmup', type=int, default=500, help='untimed first steps (sim)')
    parser.add_argument('--retry-timeout', type=float, default=0.2, help='[s] (sim)')
    parser.add_argument('--run-timeout', type=float, default=120.0, help='[s] (sim)')
    parser.add_argument('--clock', action='store_true',
                        help='the sim publishes /clock, the others run on it')
    parser.add_argument('--wire', action='store_true',
                        help='serialized bytes (pendubot_msgs_py.wire), raw subscriptions')
    args, ros_args = parser.parse_known_args(argv)

    context = Context()
    rclpy.init(args=ros_args, context=context)
    qos = ring_qos(args.depth, args.reliability)
    node: Node
    if args.role == 'sim':
        node = RingSim(qos, context, args.steps, args.warmup, args.retry_timeout, args.clock,
                       args.wire)
    elif args.role == 'observer':
        node = RingObserver(qos, context, args.clock, args.wire)
    else:
        node = RingController(qos, context, args.clock, args.wire)
    executor = make_executor(args.executor, context)
    executor.add_node(node)
    status = 0
    try:
        if isinstance(node, RingSim):
            executor.spin_until_future_complete(node.done, timeout_sec=args.run_timeout)
            if node.done.done():
                print(json.dumps(node.result()), flush=True)
            else:
                print(json.dumps({'completed': False, 'retries': node.retries}), flush=True)
                status = 1
        else:
            spin_forever(executor, context)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return status


# --- the section: start the three roles for every configuration -----------------------------

HELP = 'lockstep ring sim -> observer -> controller -> sim, bare transport (steps/s)'
COLUMNS = [
    ('executor', 'executor'), ('reliability', 'reliability'), ('depth', 'depth'),
    ('clock', '/clock'), ('wire', 'bytes'),
    ('steps_per_s', 'steps/s (median)'), ('steps_per_s_min', 'min'),
    ('steps_per_s_max', 'max'), ('round_trip_us_median', 'round trip us (median)'),
    ('round_trip_us_p99', 'p99 us'), ('round_trip_us_max', 'max us'),
    ('retries', 'lost'), ('failed_runs', 'failed runs'),
]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--steps', type=int, help='timed steps per run (default 5000, quick 200)')
    parser.add_argument('--warmup', type=int, help='untimed steps per run (500, quick 50)')
    parser.add_argument('--executors', nargs='+', choices=EXECUTORS, default=list(EXECUTORS))
    parser.add_argument(
        '--reliabilities', nargs='+', choices=RELIABILITIES, default=list(RELIABILITIES)
    )
    parser.add_argument('--depths', nargs='+', type=int, default=[1, 10])


def role_command(config: dict[str, Any]) -> list[str]:
    """Command line of a ring role for ``config`` (add ``--role`` and its options)."""
    return [
        sys.executable, '-m', 'pendubot_lab.bench.ring', '--executor', config['executor'],
        '--depth', str(config['depth']), '--reliability', config['reliability'],
    ] + (['--clock'] if config.get('clock') else []) + (['--wire'] if config.get('wire') else [])


def stop_roles(procs: list[subprocess.Popen]) -> None:
    """Stop role processes: SIGTERM (SIGINT is ignored by children of background shells),
    SIGKILL for any still running after 10 s."""
    for proc in procs:
        proc.send_signal(signal.SIGTERM)
    for proc in procs:
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def run_ring(config: dict[str, Any], steps: int, warmup: int, env: dict[str, str]) -> dict:
    """Start observer, controller and sim for one run; return the sim's summary.

    On failure the summary has ``completed: False`` and an ``error`` with the roles' stderr.
    """
    base = role_command(config)
    run_timeout = 30.0 + steps / 100.0
    return run_with_peers(
        config, base + ['--role', 'sim', '--steps', str(steps), '--warmup', str(warmup),
                        '--run-timeout', str(run_timeout)], env, run_timeout + 30.0)


def run_with_peers(config: dict[str, Any], sim_command: list[str], env: dict[str, str],
                   timeout: float) -> dict:
    """The observer and controller roles of ``config``, then ``sim_command`` until it ends
    (at most ``timeout`` s); the JSON summary it printed last (``completed: False`` and an
    ``error`` with the roles' stderr on failure)."""
    base = role_command(config)
    with tempfile.TemporaryFile('w+') as err:
        peers = [
            start_child(base + ['--role', role], env, stdout=subprocess.DEVNULL, stderr=err)
            for role in ('observer', 'controller')
        ]
        try:
            sim = subprocess.run(sim_command, env=env, capture_output=True, text=True,
                                 timeout=timeout)
        except subprocess.TimeoutExpired:
            sim = None
        finally:
            stop_roles(peers)
        err.seek(0)
        peer_err = err.read()
    summary: dict[str, Any] = {'completed': False}
    try:
        if sim is not None:
            summary = json.loads(sim.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        pass
    if not summary.get('completed') or 'Traceback' in peer_err:
        summary['completed'] = False
        summary['error'] = ((sim.stderr if sim else 'sim timed out') + peer_err)[-2000:]
    return summary


def summarise(config: dict[str, Any], runs: list[dict]) -> dict[str, Any]:
    """One table row: medians over the completed runs of a configuration."""
    done = [run for run in runs if run.get('completed')]
    row: dict[str, Any] = dict(config)
    row['failed_runs'] = len(runs) - len(done)
    row['runs'] = runs
    if not done:
        row['steps_per_s'] = float('nan')
        return row
    rates = [run['steps_per_s'] for run in done]
    row.update(
        steps_per_s=statistics.median(rates),
        steps_per_s_min=min(rates),
        steps_per_s_max=max(rates),
        round_trip_us_median=statistics.median(r['round_trip_us_median'] for r in done),
        round_trip_us_p99=statistics.median(r['round_trip_us_p99'] for r in done),
        round_trip_us_max=max(r['round_trip_us_max'] for r in done),
        retries=sum(r['retries'] for r in done),
    )
    return row


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run every executor/QoS configuration ``repeats`` times, interleaved, and summarise."""
    quick = args.quick
    repeats = args.repeats or (1 if quick else 5)
    steps = args.steps or (200 if quick else 5000)
    warmup = args.warmup if args.warmup is not None else (50 if quick else 500)
    env = localhost_only_env(claim_free_domain_id())
    configs = [
        {'executor': e, 'reliability': r, 'depth': d, 'clock': False, 'wire': False}
        for e, r, d in itertools.product(args.executors, args.reliabilities, args.depths)
    ]
    # The whole lockstep protocol (/clock too) on the graph's executor and QoS.
    configs += [{'executor': e, 'reliability': 'reliable', 'depth': LOOP_DEPTH, 'clock': True,
                 'wire': False} for e in args.executors]
    # ... and on the lab nodes' message path (serialized bytes).
    configs += [{'executor': e, 'reliability': 'reliable', 'depth': LOOP_DEPTH, 'clock': True,
                 'wire': True} for e in args.executors]
    runs: list[list[dict]] = [[] for _ in configs]
    loads = []
    for repeat in range(repeats):  # interleaved, so slow drifts of the machine hit all alike
        for config, config_runs in zip(configs, runs, strict=True):
            loads.append(os.getloadavg()[0])
            summary = run_ring(config, steps, warmup, env)
            config_runs.append(summary)
            state = f"{summary['steps_per_s']:.0f} steps/s" if summary['completed'] else 'FAILED'
            print(f'[ring] run {repeat + 1}/{repeats} {config}: {state}', file=sys.stderr)
    rows = [summarise(config, config_runs) for config, config_runs in zip(configs, runs,
                                                                           strict=True)]
    notes = [
        f'{repeats} run(s) per configuration, {steps} timed steps after {warmup} warm-up steps;',
        "'lost': steps resent after 0.2 s without an answer (a message lost on the way).",
        "'/clock' yes: the sim also publishes /clock each step and the others use_sim_time "
        '(the whole lockstep protocol, as the graph runs it).',
        "'bytes' True: the roles take and send serialized bytes (pendubot_msgs_py.wire, raw "
        'subscriptions) as the lab nodes do; False: message objects (parse_*/make_*).',
        'events: spun in 1 s timed slices; its untimed spin busy-loops in the rclpy 7.1.6 '
        'wheels.',
        f'load average (1 min) at the runs: median {statistics.median(loads):.2f}, '
        f'range {min(loads):.2f}-{max(loads):.2f} ({os.cpu_count()} cores)',
    ]
    for row in rows:
        for failed in (r for r in row['runs'] if not r.get('completed')):
            notes.append(f"failed {row['executor']}/{row['reliability']}/{row['depth']}"
                         f"{'/clock' if row['clock'] else ''}: "
                         f"{failed.get('error', '')[-300:]}")
    config = {'repeats': repeats, 'steps': steps, 'warmup': warmup, 'quick': quick,
              'load_1min': loads}
    return {'columns': COLUMNS, 'rows': rows, 'config': config, 'notes': notes}


if __name__ == '__main__':
    sys.exit(main())
