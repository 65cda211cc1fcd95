"""Benchmarks of the Pendubot lab emulator, one subcommand per section.

    scripts/bench.py ring [--quick] [--repeats N] [--json PATH]   # transport limit
    scripts/bench.py lockstep ...    # full graph in lockstep, and its ratio to the ring
    scripts/bench.py realtime ...    # real-time graph at 500 Hz and 1 kHz
    scripts/bench.py inprocess ...   # the closed loop without ROS
    scripts/bench.py breakdown ...   # what each lab node adds to a lockstep step
    scripts/bench.py view ...        # lockstep with the live view, with and without a client
    scripts/bench.py learning ...    # a step of PendubotLab-v0 beside a loop sample
    scripts/bench.py all  [--quick] ...                             # every section
    scripts/bench.py all --baseline TREE   # and the nodes of an older checkout, interleaved
    scripts/bench.py inprocess --baseline COMMIT  # a commit, checked out for the run

Every section prints a table and stores its results under ``sections.<name>`` in one JSON
file (default ``out/bench.json``; other sections already in the file are kept), together
with a ``meta`` record of the machine and software versions.

A section lives in a module next to this script and is registered in ``load_sections``:
``add_arguments(parser)`` adds its own options, ``run(args)`` returns the keyword arguments
of a ``SectionResult``. Graph processes a section starts must run in
``localhost_only_env(claim_free_domain_id())`` so that they discover only on this machine,
on a domain of their own.
"""

import argparse
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
import datetime
import importlib.metadata
import json
import math
import os
from pathlib import Path
import platform
import shutil
import subprocess
import sys
import tempfile
from typing import Any

import rclpy.utilities

from pendubot_lab.bench import breakdown as bench_breakdown
from pendubot_lab.bench import inprocess as bench_inprocess
from pendubot_lab.bench import learning as bench_learning
from pendubot_lab.bench import lockstep as bench_lockstep
from pendubot_lab.bench import realtime as bench_realtime
from pendubot_lab.bench import ring as bench_ring
from pendubot_lab.bench import view as bench_view
from pendubot_msgs_py.node_tools import EXECUTOR_ENV, EXECUTORS

DEFAULT_JSON = Path('out') / 'bench.json'


@dataclass
class SectionResult:
    """What a section reports: ``rows`` shown as a table with ``columns``, all kept in JSON.

    ``columns`` are ``(row key, table header)`` pairs; ``config`` records the options used;
    ``notes`` are printed under the table.
    """

    columns: list[tuple[str, str]]
    rows: list[dict[str, Any]]
    config: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


@dataclass
class Section:
    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], dict[str, Any]]


def format_cell(value: Any) -> str:
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f'{value:.0f}' if abs(value) >= 100 else f'{value:.3g}'
    return str(value)


def print_table(title: str, result: SectionResult) -> None:
    headers = [header for _, header in result.columns]
    cells = [[format_cell(row.get(key, '')) for key, _ in result.columns] for row in result.rows]
    widths = [max([len(h)] + [len(c[i]) for c in cells]) for i, h in enumerate(headers)]
    print(f'\n== {title} ==')
    print('  '.join(h.rjust(w) for h, w in zip(headers, widths, strict=True)))
    print('  '.join('-' * w for w in widths))
    for row in cells:
        print('  '.join(c.rjust(w) for c, w in zip(row, widths, strict=True)))
    for note in result.notes:
        print(f'  {note}')


def meta() -> dict[str, Any]:
    try:
        rclpy_version = importlib.metadata.version('ros-jazzy-rclpy')
    except importlib.metadata.PackageNotFoundError:
        rclpy_version = 'unknown'
    return {
        'date': datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds'),
        'host': platform.node(),
        'cpus': os.cpu_count(),
        'platform': platform.platform(),
        'python': platform.python_version(),
        'rclpy': rclpy_version,
        'rmw': rclpy.utilities.get_rmw_implementation_identifier(),
    }


def write_json(path: Path, results: dict[str, SectionResult]) -> None:
    """Merge ``results`` into the JSON file at ``path`` (sections not run are kept)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        data = {}
    data['meta'] = meta()
    sections = data.setdefault('sections', {})
    for name, result in results.items():
        sections[name] = {'config': result.config, 'rows': result.rows, 'notes': result.notes}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + '.tmp')
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + '\n')
    tmp.replace(path)


@contextmanager
def baseline_tree(baseline: Path | None) -> Iterator[Path | None]:
    """The ``--baseline`` checkout: a directory as it is; anything else is taken for a commit
    of the repository of the working directory, checked out for the run with
    ``git worktree add --detach`` into a temporary directory and removed afterwards."""
    if baseline is None or baseline.is_dir():
        yield baseline
        return
    try:
        commit = subprocess.run(['git', 'rev-parse', '--verify', f'{baseline}^{{commit}}'],
                                capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        sys.exit(f'--baseline {baseline}: neither a directory nor a commit of this repository')
    parent = Path(tempfile.mkdtemp(prefix='bench-baseline-'))
    tree = parent / commit[:12]
    subprocess.run(['git', 'worktree', 'add', '--detach', str(tree), commit],
                   capture_output=True, check=True)
    print(f'baseline: commit {commit[:12]} checked out in {tree}', flush=True)
    try:
        yield tree
    finally:
        subprocess.run(['git', 'worktree', 'remove', '--force', str(tree)], capture_output=True)
        shutil.rmtree(parent, ignore_errors=True)


def load_sections() -> dict[str, Section]:
    registered = [
        Section('ring', bench_ring.HELP, bench_ring.add_arguments, bench_ring.run),
        Section('lockstep', bench_lockstep.HELP, bench_lockstep.add_arguments,
                bench_lockstep.run),
        Section('realtime', bench_realtime.HELP, bench_realtime.add_arguments,
                bench_realtime.run),
        Section('inprocess', bench_inprocess.SECTION_HELP,
                bench_inprocess.add_section_arguments, bench_inprocess.run_section),
        Section('breakdown', bench_breakdown.HELP, bench_breakdown.add_arguments,
                bench_breakdown.run),
        Section('view', bench_view.HELP, bench_view.add_arguments, bench_view.run),
        Section('learning', bench_learning.HELP, bench_learning.add_arguments,
                bench_learning.run),
    ]
    return {section.name: section for section in registered}


def main(argv: list[str] | None = None) -> int:
    sections = load_sections()
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('--quick', action='store_true', help='small runs, for a smoke test')
    common.add_argument('--repeats', type=int, help='runs per configuration (median reported)')
    common.add_argument('--json', type=Path, default=DEFAULT_JSON, help='results file')
    common.add_argument(
        '--baseline', type=Path, metavar='TREE',
        help='lockstep, realtime, breakdown: also run the nodes (view: the live view; '
             'inprocess: the closed loop) of another checkout of this repository (e.g. `git '
             'worktree add TREE <commit>`), or of a commit (checked out for the run), '
             'interleaved, for before/after numbers')
    common.add_argument(
        '--baseline-executors', nargs='+', choices=EXECUTORS, default=['single'],
        help="the baseline's executors (default: single; a tree older than "
             f'${EXECUTOR_ENV} spins rclpy.spin, the single-threaded one, whatever is asked)')
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='section', required=True)
    for section in sections.values():
        section.add_arguments(sub.add_parser(section.name, help=section.help, parents=[common]))
    sub.add_parser('all', help='every section with its own defaults', parents=[common])
    args = parser.parse_args(argv)
    with baseline_tree(args.baseline) as tree:
        args.baseline = tree
        return run_sections(parser, sections, args)


def run_sections(parser: argparse.ArgumentParser, sections: dict[str, Section],
                 args: argparse.Namespace) -> int:
    """Run the section ``args.section`` (or all), print their tables, write the JSON."""
    results: dict[str, SectionResult] = {}
    for name, section in sections.items():
        if args.section == 'all':
            shared = ['--quick'] * args.quick + ['--json', str(args.json)]
            shared += [] if args.repeats is None else ['--repeats', str(args.repeats)]
            shared += [] if args.baseline is None else ['--baseline', str(args.baseline),
                                                        '--baseline-executors',
                                                        *args.baseline_executors]
            section_args = parser.parse_args([name] + shared)
        elif args.section == name:
            section_args = args
        else:
            continue
        results[name] = SectionResult(**section.run(section_args))
        print_table(f'{name}: {section.help}', results[name])
    write_json(args.json, results)
    print(f'\nresults written to {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
