"""The ring paced by a wall-clock timer: the transport's own floor for the real-time loop.

The three bare roles of `pendubot_lab.bench.ring` (serialized bytes, raw subscriptions, the
lab nodes' QoS and executor), but the sim sends step ``k + 1`` at its next timer tick, as
the lab's real-time sim samples, whether or not the answer to step ``k`` has come. A step
whose answer has not come by the next tick is late, as the sim node counts it. What the
bare ring loses this way, no lab node's work causes: it is what this machine's scheduling
and DDS give a three-process loop at that rate.

``bench.py realtime`` runs it beside the graph at every rate; on its own,
``python -m pendubot_lab.bench.ring_paced --spawn --rate HZ --seconds S`` starts the three
roles and prints the sim's summary as one JSON line (without ``--spawn``: the sim role).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Any

import rclpy
from rclpy.context import Context

from pendubot_lab.bench.ring import RingSim, ring_qos, run_with_peers
from pendubot_lab.rig.isolation import claim_free_domain_id, localhost_only_env
from pendubot_msgs_py.node_tools import make_executor
from pendubot_msgs_py.qos import LOOP_DEPTH
from pendubot_msgs_py.wire import decode_voltage

#: The roles' configuration: the lab nodes' message path, QoS and default executor.
CONFIG: dict[str, Any] = {'executor': 'events', 'reliability': 'reliable',
                          'depth': LOOP_DEPTH, 'clock': False, 'wire': True}


class PacedRingSim(RingSim):
    """Sends a step every 1 / ``rate_hz`` s (wall clock); counts the late answers."""

    def __init__(self, context: Context, rate_hz: float, steps: int, warmup: int) -> None:
        super().__init__(ring_qos(CONFIG['depth'], CONFIG['reliability']), context, steps,
                         warmup, retry_timeout=1e9, wire=CONFIG['wire'])
        self.late = 0
        self._answered = True
        self.create_timer(1.0 / rate_hz, self._tick)

    def _supervise(self) -> None:
        """No resends: a lost or late answer counts as late."""

    def _tick(self) -> None:
        if self.done.done():
            return
        if self._k < 0:
            self._start_if_matched()
            return
        if not self._answered and self._k >= self._warmup:
            self.late += 1
        if self._k + 1 == self._total:
            self.done.set_result(time.perf_counter_ns())
            return
        if self._k + 1 == self._warmup:
            self._t_start_ns = time.perf_counter_ns()
        self._answered = False
        self._send(self._k + 1)

    def _on_voltage(self, msg: bytes) -> None:
        now_ns = time.perf_counter_ns()
        if self._k < 0 or decode_voltage(msg) != float(self._k):
            self.stale += 1
            return
        if not self._answered and self._k >= self._warmup:
            self._round_trips_ns.append(now_ns - self._sent_ns)
        self._answered = True

    def result(self) -> dict:
        summary = super().result() if self._round_trips_ns else {'completed': True}
        timed = self._total - self._warmup
        summary.update(steps=timed, late=self.late, late_share=self.late / timed)
        return summary


def run_paced_ring(rate_hz: float, seconds: float, warmup_s: float, env: dict[str, str]
                   ) -> dict[str, Any]:
    """One run: the observer and controller roles, then this sim; its summary (with
    ``completed: False`` and ``error`` on failure)."""
    return run_with_peers(
        CONFIG, [sys.executable, '-m', 'pendubot_lab.bench.ring_paced', '--rate', str(rate_hz),
                 '--seconds', str(seconds), '--warmup', str(warmup_s)], env,
        60.0 + warmup_s + seconds)


def paced_ring_row(rate_hz: float, runs: list[dict]) -> dict[str, Any]:
    """The realtime table's row of the bare ring at ``rate_hz`` (medians over its runs)."""
    done = [r for r in runs if r.get('completed')]
    row: dict[str, Any] = {'rate_hz': rate_hz, 'nodes': 'bare ring',
                           'executor': CONFIG['executor'], 'failed_runs': len(runs) - len(done),
                           'runs': runs}
    for key, column, scale in (('late_share', 'late_percent', 100.0),
                               ('round_trip_us_median', 'latency_us_median', 1.0),
                               ('round_trip_us_p99', 'latency_us_p99', 1.0)):
        values = [r[key] for r in done if key in r]
        row[column] = scale * statistics.median(values) if values else float('nan')
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=500.0, help='[Hz]')
    parser.add_argument('--seconds', type=float, default=30.0, help='[s] timed')
    parser.add_argument('--warmup', type=float, default=3.0, help='[s] untimed first')
    parser.add_argument('--spawn', action='store_true',
                        help='start the observer and controller roles too (standalone)')
    args, ros_args = parser.parse_known_args(argv)
    if args.spawn:
        print(json.dumps(run_paced_ring(args.rate, args.seconds, args.warmup,
                                        localhost_only_env(claim_free_domain_id()))), flush=True)
        return 0
    context = Context()
    rclpy.init(args=ros_args, context=context)
    node = PacedRingSim(context, args.rate, round(args.seconds * args.rate),
                        round(args.warmup * args.rate))
    executor = make_executor(CONFIG['executor'], context)
    executor.add_node(node)
    try:
        executor.spin_until_future_complete(node.done, timeout_sec=60.0 + args.seconds
                                            + args.warmup)
        print(json.dumps(node.result() if node.done.done() else {'completed': False}),
              flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0


if __name__ == '__main__':
    sys.exit(main())
