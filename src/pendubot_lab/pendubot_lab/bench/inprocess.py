"""In-process benchmark: how much faster than real time the closed loop runs without ROS.

Times `pendubot_lab.closed_loop.simulate` (plant, encoders, observer and supervisor in
one process, the lockstep graph's exact sample sequence) for the thesis experiment: swing-up
from hanging, then balance in conditional mode with the -1.6 V disturbance, 1250-count
encoders and the eps = 8 ms observer. The figure of merit is the real-time factor, simulated
seconds per wall-clock second (goal: at least 50), as the median of ``--repeats`` runs.

    scripts/bench.py inprocess                 # 60 s simulated, 3 repeats
    scripts/bench.py inprocess --quick         # a 5 s run, once
    scripts/bench.py inprocess --rate 1000 --json out/bench_1khz.json
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import platform
import statistics
import subprocess
import sys
import time

from pendubot_controller.laws import MODES
from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.closed_loop import LoopConfig, simulate
from pendubot_lab.ensemble import lab_executor, map_runs
from pendubot_lab.experiment import THESIS_CASES
from pendubot_lab.experiment_runs import members, run_member
from pendubot_lab.launcher import checkout_pythonpath
from pendubot_model.run_defaults import SAMPLE_RATE_HZ, sample_period_ns

DEFAULT_JSON = Path('out') / 'bench_inprocess.json'
GOAL_REAL_TIME_FACTOR = 50.0
QUICK_DURATION = 5.0


def measure_inprocess(duration: float = 60.0, rate_hz: float = SAMPLE_RATE_HZ, repeats: int = 3,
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
    parser.add_argument('--rate', type=float, default=SAMPLE_RATE_HZ, help='sample rate [Hz]')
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

SECTION_HELP = 'closed loop in one process, no ROS (real-time factor, ensembles)'
SECTION_COLUMNS = [
    ('row', 'row'), ('rate_hz', 'rate Hz'), ('duration_s', 'simulated s'),
    ('repeats', 'runs'), ('real_time_factor', 'x real time (median)'),
    ('real_time_factor_best', 'best'), ('us_per_sample', 'us/sample'),
    ('goal_real_time_factor', 'goal'), ('meets_goal', 'goal met'), ('workers', 'workers'),
    ('runs_per_s', 'runs/s'), ('speedup', 'speed-up'), ('ratio', 'ratio'),
]
#: Timing of one run in a fresh interpreter (this tree's packages or a baseline's).
TIMED_RUN = """
import json, sys, time
try:  # a tree from before the lab's tools had a package of their own
    from pendubot_controller.closed_loop import LoopConfig, simulate
except ImportError:
    from pendubot_lab.closed_loop import LoopConfig, simulate
from pendubot_controller.supervisor import SupervisorSettings
duration, rate = float(sys.argv[1]), float(sys.argv[2])
settings = SupervisorSettings(integrator_mode='conditional', disturbance_voltage=-1.6)
simulate(LoopConfig(duration=0.2, rate_hz=rate, supervisor=settings))
t0 = time.perf_counter()
simulate(LoopConfig(duration=duration, rate_hz=rate, supervisor=settings))
print(json.dumps(time.perf_counter() - t0))
"""
ENSEMBLE_GOAL_SPEEDUP = 1.8


def timed_run(tree: Path | None, duration: float, rate_hz: float) -> float:
    """Wall time [s] of one thesis run of ``duration`` with the installed packages, or with
    those of another checkout ``tree`` (its ``src/*`` put first on the path)."""
    env = dict(os.environ)
    if tree is not None:
        env['PYTHONPATH'] = checkout_pythonpath(tree)
    out = subprocess.run([sys.executable, '-c', TIMED_RUN, str(duration), str(rate_hz)],
                         env=env, capture_output=True, text=True, check=True, timeout=600)
    return float(out.stdout.strip().splitlines()[-1])


def compare_with_baseline(baseline: Path, duration: float, rate_hz: float,
                          repeats: int) -> list[dict]:
    """This tree and ``baseline``, each run in a fresh interpreter, interleaved."""
    walls: dict[str, list[float]] = {'this tree': [], 'baseline': []}
    for _ in range(repeats):
        walls['this tree'].append(timed_run(None, duration, rate_hz))
        walls['baseline'].append(timed_run(baseline.resolve(), duration, rate_hz))
    factors = {k: duration / statistics.median(v) for k, v in walls.items()}
    return [{'row': f'per run, {name}', 'rate_hz': rate_hz, 'duration_s': duration,
             'repeats': repeats, 'real_time_factor': factors[name],
             'real_time_factor_best': duration / min(walls[name]), 'wall_s': walls[name],
             'ratio': factors[name] / factors['baseline'],
             'tree': 'installed' if name == 'this tree' else str(baseline)}
            for name in walls]


def measure_ensemble(workers: int, runs: int, duration: float) -> dict:
    """Runs per second of an ensemble of the thesis case on a pool of ``workers``.

    The pool is started and warmed (every worker imports the lab and runs once) before
    the clock starts, so the figure is the steady rate a long sweep sees.
    """
    case = THESIS_CASES[3]  # conditional mu = 0.25, d = -1.6 V
    warm = [(m, 0.2) for m in members(case, workers)]
    jobs = [(m, duration) for m in members(case, runs)]
    with lab_executor(workers=workers) as pool:
        map_runs(run_member, warm, pool)
        t0 = time.perf_counter()
        map_runs(run_member, jobs, pool)
        wall = time.perf_counter() - t0
    return {'row': f'ensemble, {workers} worker(s)', 'workers': workers, 'repeats': runs,
            'duration_s': duration, 'rate_hz': case.rate, 'wall_s': wall,
            'runs_per_s': runs / wall, 'real_time_factor': runs * duration / wall / workers}


def add_section_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--duration', type=float,
                        help='simulated seconds per run (default 60, quick 5)')
    parser.add_argument('--rate', type=float, default=SAMPLE_RATE_HZ, help='sample rate [Hz]')
    parser.add_argument('--ensemble-runs', type=int,
                        help='runs of the ensemble rows (default 16, quick 4)')


def run_section(args: argparse.Namespace) -> dict:
    """The ``inprocess`` section: `measure_inprocess` of the thesis run, the same against
    a baseline tree (``--baseline``), and ensembles on 1 and 2 workers."""
    duration = args.duration or (QUICK_DURATION if args.quick else 60.0)
    repeats = args.repeats or (1 if args.quick else 3)
    load = os.getloadavg()[0]
    result = measure_inprocess(duration, args.rate, repeats)
    result.update(row='thesis run', load_1min=load)
    rows = [result]
    if getattr(args, 'baseline', None) is not None:
        rows += compare_with_baseline(args.baseline, duration, args.rate, max(repeats, 3))
    ensemble_runs = args.ensemble_runs or (4 if args.quick else 16)
    ensemble_duration = min(duration, 10.0)
    single, double = (measure_ensemble(w, ensemble_runs, ensemble_duration) for w in (1, 2))
    double['speedup'] = double['runs_per_s'] / single['runs_per_s']
    rows += [single, double]
    notes = [f"thesis run: {result['mode']} (mu {result['mu']}), d = "
             f"{result['disturbance_v']} V, catch at {result['catch_time_s']} s; "
             f'load average (1 min) at the start: {load:.2f}',
             f"ensemble: {ensemble_runs} runs of {ensemble_duration:g} s; 2 workers "
             f"{double['speedup']:.2f}x the runs/s of 1 (goal >= {ENSEMBLE_GOAL_SPEEDUP} on "
             f'{os.cpu_count()} cores); x real time of an ensemble row is per worker']
    if len(rows) > 3:
        notes.append(f"per run against the baseline: {rows[1]['ratio']:.2f}x its speed "
                     '(both in fresh interpreters, interleaved)')
    config = {'duration_s': duration, 'repeats': repeats, 'quick': args.quick,
              'ensemble_runs': ensemble_runs, 'ensemble_duration_s': ensemble_duration}
    return {'columns': SECTION_COLUMNS, 'rows': rows, 'config': config, 'notes': notes}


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
