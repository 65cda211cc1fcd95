#!/usr/bin/env python3
"""In-process benchmark: how much faster than real time the closed loop runs without ROS.

Times `pendubot_controller.closed_loop.simulate` (plant, encoders, observer and supervisor in
one process, the lockstep graph's exact sample sequence) for the thesis experiment: swing-up
from hanging, then balance in conditional mode with the -1.6 V disturbance, 1250-count
encoders and the eps = 8 ms observer. The figure of merit is the real-time factor, simulated
seconds per wall-clock second (goal: at least 50), as the median of ``--repeats`` runs.

    scripts/bench_inprocess.py                 # 60 s simulated, 3 repeats
    scripts/bench_inprocess.py --quick         # a 5 s run, once
    scripts/bench_inprocess.py --rate 1000 --json out/bench_1khz.json

Other scripts can import `measure_inprocess` (e.g. with importlib from this folder).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import platform
import statistics
import sys
import time

from pendubot_controller.closed_loop import LoopConfig, sample_period_ns, simulate
from pendubot_controller.laws import MODES
from pendubot_controller.supervisor import SupervisorSettings

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_JSON = REPO_ROOT / 'out' / 'bench_inprocess.json'
GOAL_REAL_TIME_FACTOR = 50.0
QUICK_DURATION = 5.0


def measure_inprocess(duration: float = 60.0, rate_hz: float = 500.0, repeats: int = 3,
                      mode: str = 'conditional', mu: float = 0.25,
                      disturbance: float = -1.6) -> dict:
    """Time `repeats` closed-loop runs of `duration` simulated seconds at `rate_hz`.

    Returns a JSON-ready dict: the settings, every run's wall time [s], and the medians:
    ``real_time_factor`` (simulated s per wall s), ``samples_per_s`` and ``us_per_sample``;
    ``real_time_factor_best`` is the fastest run, a steadier figure on a busy machine.
    """
    if not (duration > 0 and repeats >= 1):
        raise ValueError(f'need duration > 0 and repeats >= 1, got {duration!r}, {repeats!r}')
    sample_period_ns(rate_hz)  # validates the rate
    settings = SupervisorSettings(integrator_mode=mode, mu=mu, disturbance_voltage=disturbance)
    config = LoopConfig(duration=duration, rate_hz=rate_hz, supervisor=settings)
    simulate(LoopConfig(duration=0.2, rate_hz=rate_hz, supervisor=settings))  # warm-up
    walls, cpus = [], []
    trajectory = None
    for _ in range(repeats):
        wall0, cpu0 = time.perf_counter(), time.process_time()
        trajectory = simulate(config)
        walls.append(time.perf_counter() - wall0)
        cpus.append(time.process_time() - cpu0)
    samples = len(trajectory.t)
    simulated = float(trajectory.t[-1] - trajectory.t[0]) + 1.0 / rate_hz
    wall = statistics.median(walls)
    factor = simulated / wall
    return {
        'benchmark': 'inprocess',
        'duration_s': duration,
        'rate_hz': rate_hz,
        'repeats': repeats,
        'mode': mode,
        'mu': mu,
        'disturbance_v': disturbance,
        'samples': samples,
        'simulated_s': simulated,
        'wall_s': walls,
        'cpu_s': cpus,
        'wall_median_s': wall,
        'real_time_factor': factor,
        'real_time_factor_runs': [simulated / w for w in walls],
        'real_time_factor_best': simulated / min(walls),
        'samples_per_s': samples / wall,
        'us_per_sample': wall / samples * 1e6,
        'catch_time_s': trajectory.catch_time(),
        'goal_real_time_factor': GOAL_REAL_TIME_FACTOR,
        'meets_goal': factor >= GOAL_REAL_TIME_FACTOR,
        'python': platform.python_version(),
        'machine': platform.machine(),
        'cpus': os.cpu_count(),
    }


def format_table(result: dict) -> str:
    """The result as a small human-readable table."""
    runs = ', '.join(f'{w:.3f}' for w in result['wall_s'])
    rows = [
        ('run', f"{result['mode']} (mu {result['mu']}), d = {result['disturbance_v']} V"),
        ('simulated', f"{result['simulated_s']:.3f} s at {result['rate_hz']:.0f} Hz "
                      f"({result['samples']} samples)"),
        ('wall per run', f'{runs} s (median {result["wall_median_s"]:.3f} s)'),
        ('real-time factor', f"{result['real_time_factor']:.1f} x "
                             f"(goal >= {result['goal_real_time_factor']:.0f}: "
                             f"{'met' if result['meets_goal'] else 'NOT met'}; "
                             f"best run {result['real_time_factor_best']:.1f} x)"),
        ('per sample', f"{result['us_per_sample']:.1f} us "
                       f"({result['samples_per_s']:.0f} samples/s)"),
        ('catch', 'never' if result['catch_time_s'] is None
         else f"{result['catch_time_s']:.3f} s"),
    ]
    width = max(len(name) for name, _ in rows)
    return '\n'.join(f'{name:<{width}}  {value}' for name, value in rows)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=None,
                        help='simulated seconds per run (default 60, or 5 with --quick)')
    parser.add_argument('--rate', type=float, default=500.0, help='sample rate [Hz]')
    parser.add_argument('--repeats', type=int, default=None,
                        help='runs to time; the median is reported (default 3, 1 with --quick)')
    parser.add_argument('--mode', choices=MODES, default='conditional')
    parser.add_argument('--mu', type=float, default=0.25)
    parser.add_argument('--disturbance', type=float, default=-1.6, help='[V], in balance')
    parser.add_argument('--json', type=Path, default=DEFAULT_JSON,
                        help=f'where to write the result (default {DEFAULT_JSON})')
    parser.add_argument('--quick', action='store_true', help='a short run, once')
    args = parser.parse_args(argv)
    if args.duration is None:
        args.duration = QUICK_DURATION if args.quick else 60.0
    if args.repeats is None:
        args.repeats = 1 if args.quick else 3
    return args


# --- the section of scripts/bench.py --------------------------------------------------------

SECTION_HELP = 'closed loop in one process, no ROS (real-time factor)'
SECTION_COLUMNS = [
    ('rate_hz', 'rate Hz'), ('duration_s', 'simulated s'), ('repeats', 'runs'),
    ('real_time_factor', 'x real time (median)'), ('real_time_factor_best', 'best'),
    ('us_per_sample', 'us/sample'), ('samples_per_s', 'samples/s'),
    ('goal_real_time_factor', 'goal'), ('meets_goal', 'goal met'),
]


def add_section_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--duration', type=float,
                        help='simulated seconds per run (default 60, quick 5)')
    parser.add_argument('--rate', type=float, default=500.0, help='sample rate [Hz]')


def run_section(args: argparse.Namespace) -> dict:
    """The ``inprocess`` section: `measure_inprocess` of the thesis run."""
    duration = args.duration or (QUICK_DURATION if args.quick else 60.0)
    repeats = args.repeats or (1 if args.quick else 3)
    load = os.getloadavg()[0]
    result = measure_inprocess(duration, args.rate, repeats)
    result['load_1min'] = load
    notes = [f"thesis run: {result['mode']} (mu {result['mu']}), d = "
             f"{result['disturbance_v']} V, catch at {result['catch_time_s']} s; "
             f'load average (1 min) at the start: {load:.2f}']
    config = {'duration_s': duration, 'repeats': repeats, 'quick': args.quick}
    return {'columns': SECTION_COLUMNS, 'rows': [result], 'config': config, 'notes': notes}


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    result = measure_inprocess(args.duration, args.rate, args.repeats, args.mode, args.mu,
                               args.disturbance)
    print(format_table(result))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2) + '\n')
    print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
