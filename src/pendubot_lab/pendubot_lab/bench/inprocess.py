"""In-process benchmark: how much faster than real time the closed loop runs without ROS.

Times `pendubot_lab.loop.closed_loop.simulate` (plant, encoders, observer and supervisor in
one process, the lockstep graph's exact sample sequence) for the thesis experiment: swing-up
from hanging, then balance in conditional mode with the -1.6 V disturbance, 1250-count
encoders and the eps = 8 ms observer. The figure of merit is the real-time factor, simulated
seconds per wall-clock second (goal: at least 50), as the median of ``--repeats`` runs.

    scripts/bench.py inprocess                 # 60 s simulated, 3 repeats
    scripts/bench.py inprocess --quick         # a 5 s run, once
    scripts/bench.py inprocess --rate 1000 --json out/bench_1khz.json
    scripts/bench.py inprocess --baseline COMMIT   # and a commit's loop, side by side

The section (``scripts/bench.py inprocess``) also times ensembles of the thesis case on 1
and 2 workers of the lab's process pool, each in a fresh interpreter and only once every
worker has started and run once (a worker still importing the lab when the clock starts
would count its start-up as the ensemble's time). With ``--baseline`` the per-run timing
and the ensembles run with that checkout's packages too, interleaved with this tree's.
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
import tempfile
import time

from pendubot_controller.law_api import law_values
from pendubot_controller.laws import MODES
from pendubot_controller.settings import law_params_of
from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.cli.shared_options import add_rate
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.rig.launcher import checkout_pythonpath
from pendubot_lab.studies.thesis import THESIS_DISTURBANCE
from pendubot_model.param_spec import number
from pendubot_model.run_defaults import SAMPLE_RATE_HZ, sample_period_ns

DEFAULT_JSON = Path('out') / 'bench_inprocess.json'
#: The conditional law's own mu [-], the thesis run's.
THESIS_MU = number(law_values('conditional', {}), 'mu')
GOAL_REAL_TIME_FACTOR = 50.0
QUICK_DURATION = 5.0


def measure_inprocess(duration: float = 60.0, rate_hz: float = SAMPLE_RATE_HZ, repeats: int = 3,
                      mode: str = 'conditional', mu: float = THESIS_MU,
                      disturbance: float = THESIS_DISTURBANCE) -> dict:
    """Time `repeats` closed-loop runs of `duration` simulated seconds at `rate_hz`.

    Returns a JSON-ready dict: the settings, every run's wall time [s], and the medians:
    ``real_time_factor`` (simulated s per wall s), ``samples_per_s`` and ``us_per_sample``;
    ``real_time_factor_best`` is the fastest run, a steadier figure on a busy machine.
    """
    if not (duration > 0 and repeats >= 1):
        raise ValueError(f'need duration > 0 and repeats >= 1, got {duration!r}, {repeats!r}')
    sample_period_ns(rate_hz)  # validates the rate
    settings = SupervisorSettings(integrator_mode=mode, disturbance_voltage=disturbance,
                                  law_params=law_params_of(mode, {'mu': mu}))
    config = LoopConfig(duration=duration, rate_hz=rate_hz, supervisor=settings)
    simulate(LoopConfig(duration=0.2, rate_hz=rate_hz, supervisor=settings))  # warm-up
    walls, cpus = [], []
    trajectory = None
    for _ in range(repeats):
        wall0, cpu0 = time.perf_counter(), time.process_time()
        trajectory = simulate(config)
        walls.append(time.perf_counter() - wall0)
        cpus.append(time.process_time() - cpu0)
    assert trajectory is not None, 'repeats >= 1'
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
        'cpu_us_per_sample': statistics.median(cpus) / samples * 1e6,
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
    add_rate(parser)
    parser.add_argument('--repeats', type=int, default=None,
                        help='runs to time; the median is reported (default 3, 1 with --quick)')
    parser.add_argument('--law', '--mode', dest='mode', choices=MODES, default='conditional',
                        help='balance law (--mode: another name of --law)')
    parser.add_argument('--mu', type=float, default=THESIS_MU)
    parser.add_argument('--disturbance', type=float, default=THESIS_DISTURBANCE,
                        help='[V], in balance')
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
    ('cpu_us_per_sample', 'CPU us/sample'),
    ('goal_real_time_factor', 'goal'), ('meets_goal', 'goal met'), ('workers', 'workers'),
    ('runs_per_s', 'runs/s'), ('speedup', 'speed-up'), ('ratio', 'ratio'),
    ('cpu_ratio', 'CPU ratio'), ('cores_used', 'cores used'), ('cpu_ms_per_run', 'CPU ms/run'),
]
#: Timing of one run in a fresh interpreter (this tree's packages or a baseline's): argv
#: duration [s], rate [Hz], disturbance [V]; prints its wall and CPU time [s] and its samples
#: as JSON.
TIMED_RUN = """
import json, sys, time
try:  # a tree from before the lab's tools had a package of their own
    from pendubot_controller.closed_loop import LoopConfig, simulate
except ImportError:
    from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_controller.supervisor import SupervisorSettings
duration, rate, disturbance = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
settings = SupervisorSettings(integrator_mode='conditional', disturbance_voltage=disturbance)
simulate(LoopConfig(duration=0.2, rate_hz=rate, supervisor=settings))
t0, cpu0 = time.perf_counter(), time.process_time()
traj = simulate(LoopConfig(duration=duration, rate_hz=rate, supervisor=settings))
print(json.dumps({'wall_s': time.perf_counter() - t0, 'cpu_s': time.process_time() - cpu0,
                  'samples': len(traj.t)}))
"""
#: An ensemble of the thesis case on the lab's executor, run as a script file of its own (so
#: that its pool's workers, started with 'spawn', import it and with it the lab of whichever
#: tree is on the path): argv workers, runs, duration [s]; prints the timed wall [s], the
#: warm-up's and the runs' CPU time [s] as JSON. The clock starts once every worker has
#: answered a short run, so neither a worker's start nor its imports count.
ENSEMBLE_RUN = """
import json, os, sys, time

from pendubot_lab.loop.ensemble import lab_executor, map_runs
from pendubot_lab.studies.experiment import THESIS_CASES
from pendubot_lab.studies.experiment_runs import members, run_member


def warm(job):
    run_member(job)
    return os.getpid()


def timed(job):
    cpu = time.process_time()
    outcome = run_member(job)
    return outcome, time.process_time() - cpu


if __name__ == '__main__':
    workers, runs, duration = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    case = THESIS_CASES[3]  # conditional mu = 0.25, d = -1.6 V
    jobs = [(m, duration) for m in members(case, runs)]
    start = time.perf_counter()
    with lab_executor(workers=workers) as pool:
        seen = set()
        while len(seen) < workers:  # a worker still starting leaves its share to the others
            if time.perf_counter() - start > 300.0:
                sys.exit(f'only {len(seen)} of {workers} workers started in 300 s')
            seen.update(map_runs(warm, [(m, 0.2) for m in members(case, workers)], pool))
        t0 = time.perf_counter()
        cpu = sum(c for _, c in map_runs(timed, jobs, pool))
        wall = time.perf_counter() - t0
    print(json.dumps({'wall_s': wall, 'warmup_s': t0 - start, 'cpu_s': cpu}))
"""
ENSEMBLE_GOAL_SPEEDUP = 1.8
THIS_TREE, BASELINE = 'this tree', 'baseline'


def tree_env(tree: Path | None) -> dict[str, str]:
    """The environment that runs this tree's packages (None) or those of checkout ``tree``
    (its ``src/*`` put first on the path)."""
    env = dict(os.environ)
    if tree is not None:
        env['PYTHONPATH'] = checkout_pythonpath(tree.resolve())
    return env


def timed_run(tree: Path | None, duration: float, rate_hz: float) -> dict:
    """Wall and CPU time [s] and samples of one thesis run of ``duration``, in a fresh
    interpreter with the installed packages (None) or those of another checkout ``tree``."""
    out = subprocess.run([sys.executable, '-c', TIMED_RUN, str(duration), str(rate_hz),
                          repr(THESIS_DISTURBANCE)],
                         env=tree_env(tree), capture_output=True, text=True, check=True,
                         timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def compare_with_baseline(baseline: Path, duration: float, rate_hz: float,
                          repeats: int) -> list[dict]:
    """This tree and ``baseline``, each run in a fresh interpreter, interleaved."""
    runs: dict[str, list[dict]] = {THIS_TREE: [], BASELINE: []}
    for _ in range(repeats):
        runs[THIS_TREE].append(timed_run(None, duration, rate_hz))
        runs[BASELINE].append(timed_run(baseline, duration, rate_hz))
    rows = []
    for name, timed in runs.items():
        walls = [r['wall_s'] for r in timed]
        samples = timed[0]['samples']
        rows.append({
            'row': f'per run, {name}', 'rate_hz': rate_hz, 'duration_s': duration,
            'repeats': repeats, 'real_time_factor': duration / statistics.median(walls),
            'real_time_factor_best': duration / min(walls), 'wall_s': walls,
            'cpu_s': [r['cpu_s'] for r in timed], 'samples': samples,
            'us_per_sample': statistics.median(walls) / samples * 1e6,
            'cpu_us_per_sample': statistics.median(r['cpu_s'] for r in timed) / samples * 1e6,
            'tree': 'installed' if name == THIS_TREE else str(baseline)})
    for row in rows:
        row['ratio'] = row['real_time_factor'] / rows[1]['real_time_factor']
        row['cpu_ratio'] = rows[1]['cpu_us_per_sample'] / row['cpu_us_per_sample']
    # each repeat's pair, run one after the other, shares the machine's state of the moment
    paired = [b['wall_s'] / t['wall_s'] for t, b in zip(runs[THIS_TREE], runs[BASELINE],
                                                         strict=True)]
    quartiles = statistics.quantiles(paired, n=4) if len(paired) > 1 else paired * 3
    rows[0]['paired_ratio'] = statistics.median(paired)
    rows[0]['paired_ratio_quartiles'] = (quartiles[0], quartiles[-1])
    return rows


def measure_ensemble(workers: int, runs: int, duration: float,
                     tree: Path | None = None) -> dict:
    """Runs per second of an ensemble of the thesis case on a pool of ``workers`` (the lab's
    `lab_executor`), in a fresh interpreter with this tree's packages or ``tree``'s.

    The pool is started and warmed (every worker imports the lab and runs once) before
    the clock starts, so the figure is the steady rate a long sweep sees.
    """
    with tempfile.TemporaryDirectory(prefix='bench-ensemble-') as folder:
        script = Path(folder) / 'ensemble_run.py'
        script.write_text(ENSEMBLE_RUN)
        out = subprocess.run([sys.executable, str(script), str(workers), str(runs),
                              str(duration)], env=tree_env(tree), capture_output=True,
                             text=True, check=True, timeout=1200)
    timed = json.loads(out.stdout.strip().splitlines()[-1])
    wall = timed['wall_s']
    name = THIS_TREE if tree is None else BASELINE
    return {'row': f'ensemble, {workers} worker(s)' + ('' if tree is None else f', {name}'),
            'workers': workers, 'repeats': runs, 'duration_s': duration,
            'rate_hz': SAMPLE_RATE_HZ, 'wall_s': wall, 'warmup_s': timed['warmup_s'],
            'runs_per_s': runs / wall, 'real_time_factor': runs * duration / wall / workers,
            'cores_used': timed['cpu_s'] / wall, 'cpu_ms_per_run': timed['cpu_s'] / runs * 1e3}


def ensemble_rows(trees: dict[str, Path | None], runs: int, duration: float,
                  repeats: int) -> list[dict]:
    """1 and 2 workers for each tree, ``repeats`` times interleaved; per row the median
    runs/s (its runs in ``runs``) and for 2 workers the speed-up over 1 (the medians' ratio;
    ``speedup_runs``: each repeat's)."""
    timed: dict[tuple[str, int], list[dict]] = {(n, w): [] for n in trees for w in (1, 2)}
    for _ in range(repeats):
        for name, tree in trees.items():
            for workers in (1, 2):
                timed[name, workers].append(measure_ensemble(workers, runs, duration, tree))
    rows = []
    for name in trees:
        pair = []
        for workers in (1, 2):
            measured = timed[name, workers]
            rate = statistics.median(m['runs_per_s'] for m in measured)
            row = {**measured[0], 'runs_per_s': rate, 'wall_s': [m['wall_s'] for m in measured],
                   'warmup_s': [m['warmup_s'] for m in measured], 'runs': measured,
                   'real_time_factor': rate * duration / workers,
                   'cores_used': statistics.median(m['cores_used'] for m in measured),
                   'cpu_ms_per_run': statistics.median(m['cpu_ms_per_run'] for m in measured)}
            pair.append(row)
        single, double = pair
        double['speedup'] = double['runs_per_s'] / single['runs_per_s']
        double['speedup_runs'] = [d['runs_per_s'] / s['runs_per_s'] for s, d in
                                  zip(timed[name, 1], timed[name, 2], strict=True)]
        rows += pair
    return rows


def add_section_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--duration', type=float,
                        help='simulated seconds per run (default 60, quick 5)')
    add_rate(parser)
    parser.add_argument('--ensemble-runs', type=int,
                        help='runs of the ensemble rows (default 16, quick 4)')
    parser.add_argument('--ensemble-repeats', type=int,
                        help='times each ensemble row is measured (default 5, quick 1)')


def run_section(args: argparse.Namespace) -> dict:
    """The ``inprocess`` section: `measure_inprocess` of the thesis run, the same against
    a baseline tree (``--baseline``), and ensembles on 1 and 2 workers (also the
    baseline's)."""
    duration = args.duration or (QUICK_DURATION if args.quick else 60.0)
    repeats = args.repeats or (1 if args.quick else 3)
    baseline = getattr(args, 'baseline', None)
    load = os.getloadavg()[0]
    result = measure_inprocess(duration, args.rate, repeats)
    result.update(row='thesis run', load_1min=load)
    rows = [result]
    per_run = []
    if baseline is not None:
        per_run = compare_with_baseline(baseline, duration, args.rate, max(repeats, 3))
        rows += per_run
    ensemble_runs = args.ensemble_runs or (4 if args.quick else 16)
    ensemble_repeats = args.ensemble_repeats or (1 if args.quick else 5)
    ensemble_duration = min(duration, 10.0)
    trees = {THIS_TREE: None, **({} if baseline is None else {BASELINE: baseline})}
    ensembles = ensemble_rows(trees, ensemble_runs, ensemble_duration, ensemble_repeats)
    rows += ensembles
    loads = [load, os.getloadavg()[0]]
    notes = [f"thesis run: {result['mode']} (mu {result['mu']}), d = "
             f"{result['disturbance_v']} V, catch at {result['catch_time_s']} s; "
             f'load average (1 min) at the start and the end: {loads[0]:.2f}, {loads[1]:.2f}']
    for name, single, double in zip(trees, ensembles[::2], ensembles[1::2], strict=True):
        notes.append(
            f"ensemble ({name}): {ensemble_runs} runs of {ensemble_duration:g} s, median of "
            f"{ensemble_repeats}; 2 workers {double['speedup']:.2f}x the runs/s of 1 (each "
            f"repeat: {', '.join(f'{r:.2f}' for r in double['speedup_runs'])}; goal >= "
            f'{ENSEMBLE_GOAL_SPEEDUP} on {os.cpu_count()} cores); x real time of an '
            "ensemble row is per worker; cores used: the runs' CPU time over the wall time "
            '(less than the workers where other jobs took the cores); CPU per run: 1 worker '
            f"{single['cpu_ms_per_run']:.0f} ms, 2 workers {double['cpu_ms_per_run']:.0f} ms")
    if per_run:
        low, high = per_run[0]['paired_ratio_quartiles']
        notes.append(f"per run against the baseline: {per_run[0]['ratio']:.2f}x its speed in "
                     f"wall time, {per_run[0]['cpu_ratio']:.2f}x in CPU time per sample (both "
                     "in fresh interpreters, interleaved); median of the repeats' paired "
                     f"ratios {per_run[0]['paired_ratio']:.3f} (quartiles {low:.3f}-{high:.3f})")
        notes.append(f"ensemble against the baseline: 2 workers {ensembles[1]['runs_per_s']:.2f}"
                     f" runs/s against {ensembles[3]['runs_per_s']:.2f} "
                     f"({ensembles[1]['runs_per_s'] / ensembles[3]['runs_per_s']:.2f}x)")
    config = {'duration_s': duration, 'repeats': repeats, 'quick': args.quick,
              'ensemble_runs': ensemble_runs, 'ensemble_duration_s': ensemble_duration,
              'ensemble_repeats': ensemble_repeats, 'load_1min': loads,
              'baseline': None if baseline is None else str(baseline)}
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
