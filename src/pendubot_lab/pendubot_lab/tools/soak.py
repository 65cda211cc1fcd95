"""Soak test of the real-time graph: a long balance with parameter changes.

Starts the three nodes in real time (the thesis experiment: conditional integrator,
-1.6 V disturbance), waits for the catch, then for ``--minutes`` changes a controller
parameter every ``--change-every`` seconds (mu 0.25/0.2, integrator mode, disturbance
-1.6/-1.5) while it samples, every ``--interval`` seconds,

* the resident memory (VmRSS from /proc) of each node process, and
* the sim's, observer's and controller's /diagnostics: steps, late samples (a sample
  period without a new command), watchdog events, phase, falls, catches.

It prints a progress line per interval, and at the end writes a JSON report and a PNG
plot (memory and late share against time) and prints the summary: memory growth per
node [MB] and its trend [MB/min], the late share per minute, and whether the arm stayed
up; a loss of balance is reported with whether the rig was held up at the time (late
samples, watchdog events, or the sim's own rate dropping: another job took the CPU).
Exit code 0 if the arm was balancing at the end and every node ran throughout. The nodes
run at niceness ``--nice`` (-10): like the lab PC's control loop, the rig must not
take its pace from whatever else the machine runs.

    .venv/bin/python scripts/soak.py --minutes 10 --json out/soak.json --plot out/soak.png
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from matplotlib.figure import Figure
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from pendubot_lab.cli.option_refusals import LabArgumentParser
from pendubot_lab.cli.shared_options import add_nice, add_rate, add_rig_options
from pendubot_lab.rig.launcher import NODES, GraphOptions, GraphProcesses
from pendubot_lab.studies.thesis import CONDITIONAL_PARAMETERS, THESIS_DISTURBANCE
from pendubot_model.model import upright_error
from pendubot_msgs_py.diagnostics import status_node, status_values
from pendubot_msgs_py.names import (
    CONTROLLER_NODE,
    DIAGNOSTICS_TOPIC,
    OBSERVER_NODE,
    SIM_NODE,
)
from pendubot_msgs_py.node_tools import SignalStop
from pendubot_msgs_py.qos import DIAGNOSTICS_QOS

#: The parameter changes, in turn: sane values a lab user would try while balancing, and
#: back to the thesis experiment's (the conditional law's mu, the thesis disturbance).
CHANGES: tuple[tuple[str, object], ...] = (
    ('mu', 0.2), ('disturbance_voltage', -1.5), ('integrator_mode', 'integral'),
    ('mu', CONDITIONAL_PARAMETERS['mu'].default), ('disturbance_voltage', THESIS_DISTURBANCE),
    ('integrator_mode', 'conditional'),
)


def rss_mb(pid: int) -> float:
    """Resident set size of a process [MB] (nan if it is gone)."""
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except (FileNotFoundError, ProcessLookupError):
        pass
    return math.nan


def nice_of(pid: int) -> int | None:
    """Niceness of a process (None if it is gone)."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            return int(f.read().rsplit(')', 1)[1].split()[16])
    except (FileNotFoundError, ProcessLookupError, IndexError, ValueError):
        return None


class SoakMonitor(Node):
    """Newest /diagnostics of each node of the rig; changes controller parameters."""

    def __init__(self, namespace: str) -> None:
        super().__init__('pendubot_soak_monitor', namespace=namespace or None)
        self.namespace = namespace
        self.diag: dict[str, dict[str, Any]] = {n: {} for n in NODES}
        self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diag,
                                 DIAGNOSTICS_QOS)
        self.param_client = AsyncParameterClient(self, CONTROLLER_NODE)
        self.pending: Future | None = None
        self.changes_ok = 0
        self.changes_refused = 0
        self.changes_unanswered = 0

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            node = status_node(status, self.namespace)
            if node is not None:
                self.diag[node] = {'message': status.message, 'level': int.from_bytes(
                    status.level, 'little') if isinstance(status.level, bytes)
                    else int(status.level),
                    **status_values(status, typed=True)}

    def change(self, name: str, new: object) -> None:
        """Ask for one parameter change (the previous one must have been answered)."""
        self.collect()
        if self.pending is not None:
            self.changes_unanswered += 1
            self.pending.cancel()
        self.pending = self.param_client.set_parameters([Parameter(name, value=new)])

    def collect(self) -> None:
        if self.pending is not None and self.pending.done():
            results = self.pending.result().results
            if all(r.successful for r in results):
                self.changes_ok += 1
            else:
                self.changes_refused += 1
            self.pending = None


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = LabArgumentParser(description=__doc__,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--minutes', type=float, default=10.0, help='soak length (default 10)')
    add_rate(parser, real_time=True)
    parser.add_argument('--interval', type=float, default=5.0,
                        help='seconds between memory and diagnostics samples (default 5)')
    parser.add_argument('--change-every', type=float, default=3.0,
                        help='seconds between parameter changes (default 3; 0 = none)')
    parser.add_argument('--json', type=Path, default=Path('out/soak.json'))
    parser.add_argument('--plot', default='out/soak.png', help='PNG plot (empty: none)')
    add_nice(parser, -10)
    parser.add_argument('--log', type=Path, default=None,
                        help="the nodes' output (default: next to the JSON, .log)")
    add_rig_options(parser)
    parser.add_argument('--catch-timeout', type=float, default=120.0,
                        help='wall seconds to wait for the first catch')
    return parser.parse_args(argv)


def trend(t_min: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y per minute (nan with fewer than 3 points)."""
    ok = np.isfinite(y)
    if ok.sum() < 3:
        return math.nan
    return float(np.polyfit(t_min[ok], y[ok], 1)[0])


def summarise(samples: list[dict[str, Any]], monitor: SoakMonitor) -> dict[str, Any]:
    t = np.array([s['t'] for s in samples])
    t_min = t / 60.0
    memory = {}
    for node in NODES:
        rss = np.array([s['rss_mb'][node] for s in samples])
        memory[node] = {'first_mb': float(rss[0]), 'last_mb': float(rss[-1]),
                        'max_mb': float(np.nanmax(rss)), 'growth_mb': float(rss[-1] - rss[0]),
                        'trend_mb_per_min': trend(t_min, rss)}
    steps = np.array([s['steps'] for s in samples], dtype=float)
    late = np.array([s['late_samples'] for s in samples], dtype=float)
    per_minute = []
    for m in range(int(math.ceil(t_min[-1] - 1e-9))):
        inside = np.flatnonzero((t_min >= m) & (t_min <= m + 1))
        if len(inside) >= 2:
            i, j = inside[0], inside[-1]
            d_steps = steps[j] - steps[i]
            per_minute.append(float((late[j] - late[i]) / d_steps) if d_steps else math.nan)
    interval_share = [s['late_share'] for s in samples[1:]]
    falls = samples[-1]['falls'] - samples[0]['falls']
    phases = [s['phase'] for s in samples]
    wall = t[-1] - t[0]
    return {
        'duration_s': float(wall),
        'memory': memory,
        'late_share_overall': float((late[-1] - late[0]) / (steps[-1] - steps[0]))
        if steps[-1] > steps[0] else math.nan,
        'late_share_per_minute': per_minute,
        'late_share_trend_per_min': trend(t_min[1:], np.array(interval_share, dtype=float)),
        'sample_rate_hz': float((steps[-1] - steps[0]) / wall) if wall > 0 else math.nan,
        'watchdog_events': samples[-1]['watchdog_events'] - samples[0]['watchdog_events'],
        'falls': falls,
        'catches': samples[-1]['catches'] - samples[0]['catches'],
        'balance_share': phases.count('balance') / len(phases),
        'balancing_at_end': phases[-1] == 'balance',
        'max_upright_error_rad': float(np.nanmax([s['upright_error'] for s in samples])),
        'parameter_changes': {'ok': monitor.changes_ok, 'refused': monitor.changes_refused,
                              'unanswered': monitor.changes_unanswered},
    }


def plot(samples: list[dict[str, Any]], path: Path) -> None:
    t = np.array([s['t'] for s in samples]) / 60.0
    fig = Figure(figsize=(8, 6))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for node in NODES:
        ax1.plot(t, [s['rss_mb'][node] for s in samples], label=node)
    ax1.set_ylabel('RSS [MB]')
    ax1.legend(loc='best', fontsize='small')
    ax1.grid(True, alpha=0.3)
    ax2.plot(t[1:], [100 * s['late_share'] for s in samples[1:]], '.-')
    ax2.set_ylabel('late samples [% of interval]')
    ax2.set_xlabel('time since the catch [min]')
    ax2.grid(True, alpha=0.3)
    fig.suptitle('Pendubot graph soak: memory and late samples (real time)')
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    stop = SignalStop()
    log_path = args.log or args.json.with_suffix('.log')
    log_path.parent.mkdir(parents=True, exist_ok=True)
    opts = GraphOptions(clock='realtime', mode='conditional', disturbance=THESIS_DISTURBANCE,
                        rate=args.rate, namespace=args.namespace, domain_id=args.domain_id,
                        nice=args.nice)
    rclpy.init(domain_id=args.domain_id, signal_handler_options=SignalHandlerOptions.NO)
    monitor = SoakMonitor(args.namespace)
    samples: list[dict[str, Any]] = []
    exit_code = 1
    with open(log_path, 'w') as log:
        graph = GraphProcesses(opts, stdout=log)
        try:
            graph.start()
            pids = graph.pids()
            time.sleep(0.5)
            niceness = {n: nice_of(pid) for n, pid in pids.items()}
            print(f"started {', '.join(f'{n} (pid {p})' for n, p in pids.items())} at "
                  f'niceness {niceness}; node output in {log_path}', flush=True)
            deadline = time.monotonic() + args.catch_timeout
            while monitor.diag[CONTROLLER_NODE].get('message') != 'balance':
                rclpy.spin_once(monitor, timeout_sec=0.1)
                if stop.why or graph.dead() or time.monotonic() > deadline:
                    raise RuntimeError(f"no catch: {stop.why or graph.dead() or 'timeout'}")
            print(f'caught: soaking for {args.minutes:g} min', flush=True)
            start = time.monotonic()
            end = start + args.minutes * 60.0
            next_sample = start
            next_change = start + args.change_every if args.change_every > 0 else math.inf
            change = 0
            while stop.why is None:
                now = time.monotonic()
                if now >= next_change:
                    monitor.change(*CHANGES[change % len(CHANGES)])
                    change += 1
                    next_change += args.change_every
                if now >= next_sample:
                    samples.append(sample(monitor, pids, now - start, samples))
                    print(progress(samples[-1]), flush=True)
                    next_sample += args.interval
                    if now >= end:
                        break
                dead = graph.dead()
                if dead:
                    print(f'node(s) died: {dead}', file=sys.stderr, flush=True)
                    break
                rclpy.spin_once(monitor, timeout_sec=0.05)
                monitor.collect()
            alive = not graph.dead()
        finally:
            codes = graph.stop()
            monitor.destroy_node()
            rclpy.try_shutdown()
    print(f'stopped ({stop.why or "done"}): exit codes {codes}', flush=True)
    if len(samples) < 2:
        print('too few samples for a report', file=sys.stderr)
        return 1
    summary = summarise(samples, monitor)
    summary['losses'] = losses(samples, args.rate)
    summary['unexplained_losses'] = sum(not loss['held_up'] for loss in summary['losses'])
    summary['nodes_ran_throughout'] = alive
    summary['niceness'] = niceness
    summary['rate_hz'] = args.rate
    report = {'summary': summary, 'samples': samples,
              'changes': [list(c) for c in CHANGES], 'change_every_s': args.change_every}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=1, allow_nan=True))
    if args.plot:
        plot(samples, Path(args.plot))
    print_summary(summary, args)
    exit_code = 0 if summary['balancing_at_end'] and alive else 1
    return exit_code


def sample(monitor: SoakMonitor, pids: dict[str, int], t: float,
           before: list[dict[str, Any]]) -> dict[str, Any]:
    sim, ctl, obs = (monitor.diag[n] for n in (SIM_NODE, CONTROLLER_NODE, OBSERVER_NODE))
    s = {'t': t, 'rss_mb': {n: rss_mb(pid) for n, pid in pids.items()},
         'steps': sim.get('step', 0), 'late_samples': sim.get('late_samples', 0),
         'watchdog_events': sim.get('watchdog_events', 0),
         'upright_error': upright_error(sim.get('q1', math.nan), sim.get('q2', math.nan)),
         'phase': ctl.get('message', '?'), 'mode': ctl.get('mode', '?'),
         'falls': ctl.get('falls', 0), 'catches': ctl.get('catches', 0),
         'estimates_stale': ctl.get('estimates_stale', None),
         'observer_restarts': obs.get('restarts', 0),
         'dropped': {n: {k: v for k, v in monitor.diag[n].items() if k.startswith('dropped_')}
                     for n in NODES}}
    if before:
        d_steps = s['steps'] - before[-1]['steps']
        s['late_share'] = ((s['late_samples'] - before[-1]['late_samples']) / d_steps
                           if d_steps > 0 else math.nan)
        s['rate_hz'] = d_steps / (t - before[-1]['t']) if t > before[-1]['t'] else math.nan
    else:
        s['late_share'] = s['rate_hz'] = math.nan
    return s


def losses(samples: list[dict[str, Any]], rate: float) -> list[dict[str, Any]]:
    """Intervals in which the arm stopped balancing, and whether the rig was held up then.

    Held up: more than 5 % late samples, a watchdog event, or fewer samples than 95 % of
    the rate (the sim itself stalled) in that interval or the one before.
    """
    out = []
    for i in range(1, len(samples)):
        if samples[i - 1]['phase'] == 'balance' and samples[i]['phase'] != 'balance':
            window = samples[max(i - 1, 1):i + 1]
            held_up = any(w['late_share'] > 0.05 or w['rate_hz'] < 0.95 * rate
                          for w in window) or (samples[i]['watchdog_events']
                                               > samples[max(i - 2, 0)]['watchdog_events'])
            out.append({'t': samples[i]['t'], 'to': samples[i]['phase'],
                        'late_share': samples[i]['late_share'],
                        'rate_hz': samples[i]['rate_hz'], 'held_up': held_up})
    return out


def progress(s: dict[str, Any]) -> str:
    rss = ' '.join(f"{n.removeprefix('pendubot_')}={v:6.1f}" for n, v in s['rss_mb'].items())
    return (f"t={s['t']:7.1f} s  phase={s['phase']:8s} mode={s['mode']:11s} "
            f"falls={s['falls']} late={100 * s['late_share']:5.1f} %  "
            f"watchdog={s['watchdog_events']}  RSS MB: {rss}")


def print_summary(summary: dict[str, Any], args: argparse.Namespace) -> None:
    print(f"\nsoak of {summary['duration_s'] / 60:.1f} min at {args.rate:g} Hz "
          f"(measured {summary['sample_rate_hz']:.1f} Hz):")
    for node, m in summary['memory'].items():
        print(f"  {node:20s} RSS {m['first_mb']:6.1f} -> {m['last_mb']:6.1f} MB "
              f"(growth {m['growth_mb']:+.2f} MB, trend {m['trend_mb_per_min']:+.3f} MB/min)")
    per_min = ', '.join(f'{100 * v:.1f}' for v in summary['late_share_per_minute'])
    print(f"  late samples: {100 * summary['late_share_overall']:.2f} % overall; per minute "
          f"[%]: {per_min}; trend {100 * summary['late_share_trend_per_min']:+.3f} %/min")
    print(f"  arm: balancing at end {summary['balancing_at_end']}, balance share "
          f"{100 * summary['balance_share']:.0f} %, falls {summary['falls']}, catches "
          f"{summary['catches']}, watchdog events {summary['watchdog_events']}")
    for loss in summary['losses']:
        print(f"  lost the balance at t={loss['t']:.0f} s ({loss['to']}): "
              f"{'the rig was held up' if loss['held_up'] else 'NOT explained by timing'} "
              f"(late {100 * loss['late_share']:.1f} %, {loss['rate_hz']:.0f} Hz)")
    pc = summary['parameter_changes']
    print(f"  parameter changes: {pc['ok']} accepted, {pc['refused']} refused, "
          f"{pc['unanswered']} unanswered")
    print(f'  report {args.json}' + (f', plot {args.plot}' if args.plot else ''))


if __name__ == '__main__':
    sys.exit(main())
