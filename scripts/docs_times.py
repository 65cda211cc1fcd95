#!/usr/bin/env python3
"""Measure again how long the commands take that the docs give a time for.

`TIMED` lists every time the docs (README.md, docs/*.md, examples/*/README.md) state for a
command: where, the words, and the command. This script runs each one as the docs write it,
one after another, from a scratch folder (so that the `out/...` it writes is not the
checkout's; `scripts/...`, `.venv/...`, `docs/...` and `examples/...` are the checkout's),
on a ROS domain no other lab process holds, and prints a table of command, stated time and
measured wall time, with the 1-minute load average it ran at. docs/timings.md quotes that
table; tests/test_docs_times.py checks that each stated time is written where `TIMED` says.

    .venv/bin/python scripts/docs_times.py              # the short ones (stated: 10 min in all)
    .venv/bin/python scripts/docs_times.py --long       # and the long ones (1.3 h more)
    .venv/bin/python scripts/docs_times.py scorecard-none own-controller   # these only
    .venv/bin/python scripts/docs_times.py --list       # what is timed, and where

Exit status 1 if a command failed: its output is in the work folder's ``<name>.log``, kept
then (and with ``--workdir``) with ``docs_times.json``, each measurement as it came.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, replace
import datetime
import json
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
#: Path prefixes of a command that name the checkout (made absolute to run from elsewhere).
CHECKOUT_PREFIXES = ('scripts/', 'docs/', 'examples/')
#: The packages' folders in a checkout (their code comes first on PYTHONPATH with --commit).
PACKAGE_DIRS = ('src/pendubot_msgs_py', 'src/pendubot_model', 'src/pendubot_sim',
                'src/pendubot_observer', 'src/pendubot_controller', 'src/pendubot_lab',
                'examples/pendubot_example_laws')
#: A measured time within this factor of the stated one (or range) is as stated.
TOLERANCE = 1.5


@dataclass(frozen=True)
class Timed:
    """One time the docs state.

    name: short id (selects it on the command line); doc: the file, relative to the
    repository; anchor: the command (or text) the time belongs to, as the doc writes it: a
    line of a code block (before its ``#`` comment; a line continued with ``\\`` counts as
    one) or a span in backticks; stated: the time as the doc words it, within `NEAR`
    characters after the anchor; low, high: the stated time [s] (a range, or the same
    twice); command: what is run (default: the anchor), from the repository's layout; per:
    the stated time is the measured one over this (a time per run); long: skipped unless
    ``--long``.
    """

    name: str
    doc: str
    anchor: str
    stated: str
    low: float
    high: float
    command: str = ''
    per: int = 1
    long: bool = False

    @property
    def run(self) -> str:
        return self.command or self.anchor


#: [characters] how far after its anchor a stated time may be written.
NEAR = 700
EXPERIMENT = '.venv/bin/python scripts/experiment.py'
OWN = "--controller-command 'python docs/examples/own_controller.py'"

#: Every time the docs state for a command; the one list `tests/test_docs_times.py` checks.
TIMED = (
    Timed('test', 'README.md', 'scripts/test', '20-35 min on 2 cores', 1200, 2100, long=True),
    Timed('experiment-runs-1', 'docs/experiment.md', f'{EXPERIMENT} --runs 1',
          'about 2.5 min on 2 cores', 150, 150),
    Timed('experiment-graph-run', 'docs/experiment.md', f'{EXPERIMENT} --graph-runs all',
          'each about 30 s on 2 cores', 30, 30, command=f'{EXPERIMENT} --runs 1', per=5),
    Timed('experiment-in-process', 'docs/experiment.md', f'{EXPERIMENT} --in-process',
          'about 30 s on 2 cores', 30, 30),
    Timed('experiment', 'docs/experiment.md', EXPERIMENT, '3-3.5 min on 2 cores', 180, 213),
    Timed('own-controller', 'docs/interface.md',
          f'.venv/bin/python scripts/start_graph.py --clock lockstep --duration 10 {OWN}',
          'about 10 s on 2 cores', 10, 10),
    Timed('own-experiment', 'docs/interface.md',
          f'{EXPERIMENT} --runs 2 --duration 10 --output out/own_experiment {OWN}',
          'about 1 min on 2 cores', 60, 60),
    Timed('scorecard', 'docs/scorecard.md',
          '.venv/bin/python scripts/scorecard.py --law conditional', '6.6 min on 2 cores',
          396, 396, long=True),
    Timed('scorecard-quick', 'docs/scorecard.md',
          '.venv/bin/python scripts/scorecard.py --law conditional --runs 8 '
          '--robustness-runs 2 --output out/scorecard-quick', '5.5 min on 2 cores', 330, 330,
          long=True),
    Timed('scorecard-none', 'docs/scorecard.md',
          '.venv/bin/python scripts/scorecard.py --law none --runs 4 --duration 30 '
          '--criteria delay --output out/scorecard-none', '15-45 s on 2 cores', 15, 45),
    Timed('robustness', 'docs/robustness.md',
          'scripts/robustness.py --runs 6 --duration 40 --workers 2', '8.9 min on 2 cores',
          534, 534, command='.venv/bin/python scripts/robustness.py --runs 6 --duration 40 '
          '--workers 2', long=True),
    Timed('bench-quick', 'docs/performance.md', '.venv/bin/python scripts/bench.py all --quick',
          '1.5-4 min on 2 cores', 90, 240),
    Timed('bench-all', 'docs/performance.md',
          '.venv/bin/python scripts/bench.py all --baseline /tmp/base', 'about 13 min on 2 cores',
          780, 780, command='.venv/bin/python scripts/bench.py all --baseline 35af563',
          long=True),  # /tmp/base: that commit's worktree; bench checks out a commit itself
    Timed('bench-lockstep-recorder', 'docs/performance.md',
          '.venv/bin/python scripts/bench.py lockstep --executors events --repeats 5 '
          '--seconds 8', 'about 5 min on 2 cores', 300, 300, long=True),
    Timed('bench-lockstep-recorder-baseline', 'docs/performance.md',
          '.venv/bin/python scripts/bench.py lockstep --executors events --repeats 5 '
          '--seconds 8 --baseline 4d46a85 --baseline-executors events',
          'about 12 min on 2 cores', 720, 720, long=True),
)


def from_checkout(command: str, checkout: Path = ROOT) -> str:
    """``command`` with each word that starts with a `CHECKOUT_PREFIXES` path (also inside
    a quoted argument) made absolute under ``checkout``, and ``.venv/`` under this
    repository (the one virtual environment)."""
    prefixes = '|'.join(re.escape(p) for p in CHECKOUT_PREFIXES)
    command = re.sub(rf'(?<![\w./-])(?={prefixes})', f'{checkout}/', command)
    return re.sub(r'(?<![\w./-])(?=\.venv/)', f'{ROOT}/', command)


def export_commit(commit: str, into: Path) -> Path:
    """The tree of ``commit`` written to ``into`` (`git archive`; the repository is left
    as it is), with each package's metadata (``setup.py egg_info``: its entry points, such
    as the balance laws, found before the installed ones); ValueError if git does not know
    the commit."""
    into.mkdir(parents=True)
    archive = subprocess.run(['git', '-C', str(ROOT), 'archive', commit], capture_output=True)
    if archive.returncode:
        raise ValueError(archive.stderr.decode().strip())
    subprocess.run(['tar', '-x', '-C', str(into)], input=archive.stdout, check=True)
    for folder in PACKAGE_DIRS:
        subprocess.run([sys.executable, 'setup.py', '-q', 'egg_info'], cwd=into / folder,
                       check=True, capture_output=True)
    return into


def load() -> float:
    return os.getloadavg()[0]


@dataclass
class Measured:
    """What one run of a `Timed` command gave: wall seconds, exit status, load averages."""

    timed: Timed
    seconds: float
    status: int
    load_before: float
    load_after: float

    @property
    def per_run(self) -> float:
        return self.seconds / self.timed.per

    def as_stated(self) -> str:
        if self.status:
            return f'failed ({self.status})'
        t = self.timed
        return 'yes' if t.low / TOLERANCE <= self.per_run <= t.high * TOLERANCE else 'no'


def measure(timed: Timed, work: Path, env: dict[str, str], timeout: float,
            checkout: Path = ROOT) -> Measured:
    """Run the command (``bash -c``, a process group of its own) in ``work``, its output to
    ``work/<name>.log``; after ``timeout`` [s] it is stopped (`stop`) and the status is -1."""
    before = load()
    start = time.monotonic()
    with open(work / f'{timed.name}.log', 'w') as log:
        proc = subprocess.Popen(['bash', '-c', from_checkout(timed.run, checkout)], cwd=work,
                                env=env, stdin=subprocess.DEVNULL, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)
        try:
            status = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            status = -1
            stop(proc)
        except KeyboardInterrupt:
            stop(proc)
            raise
    return Measured(timed, time.monotonic() - start, status, before, load())


def stop(proc: subprocess.Popen) -> None:
    """SIGINT to the process group of ``proc``, SIGKILL if it still runs 10 s later."""
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=10.0)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def shown_time(seconds: float) -> str:
    return f'{seconds:.0f} s' if seconds < 120 else f'{seconds:.0f} s ({seconds / 60:.1f} min)'


def table(results: list[Measured], timed: Sequence[Timed] = TIMED) -> str:
    """The markdown table of every `Timed` in ``timed``: measured (``results``), or not run
    this time."""
    rows = ['| command | where | stated | measured | as stated | load (1 min) |',
            '|---|---|---|---|---|---|']
    measured = {m.timed.name: m for m in results}
    for t in timed:
        what = f'`{t.anchor}`' + (f' (`{t.run}` / {t.per})' if t.per != 1 else '')
        m = measured.get(t.name)
        if m is None:
            rows.append(f"| {what} | {t.doc} | {t.stated} | not run{' (long)' * t.long} | | |")
            continue
        took = shown_time(m.per_run) + (f' ({m.seconds:.0f} s / {t.per})' if t.per != 1
                                        else '')
        rows.append(f'| {what} | {t.doc} | {t.stated} | {took} | {m.as_stated()} | '
                    f'{m.load_before:.1f}-{m.load_after:.1f} |')
    return '\n'.join(rows)


def head(commit: str | None) -> str:
    """When, on what, from which commit."""
    def git(*words: str) -> str:
        return subprocess.run(['git', '-C', str(ROOT), *words], capture_output=True,
                              text=True).stdout.strip()
    if commit is None:
        dirty = git('status', '--porcelain', '--untracked-files=no')
        code = f'commit {git("rev-parse", "--short", "HEAD")}' + (
            ' with uncommitted changes' if dirty else '')
    else:
        code = f'commit {git("rev-parse", "--short", commit)} (exported)'
    now = datetime.datetime.now(datetime.UTC).strftime('%d %b %Y %H:%M UTC')
    return (f'{now}, {code}, {os.cpu_count()} cores, load average {load():.1f} at the '
            'start')


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('names', nargs='*', metavar='NAME',
                        help='only these (see --list; a long one runs when named)')
    parser.add_argument('--long', action='store_true', help='also the long ones')
    parser.add_argument('--list', action='store_true', help='list what is timed and stop')
    parser.add_argument('--workdir', type=Path,
                        help='run in this folder and keep it (default: a temporary one)')
    parser.add_argument('--commit', metavar='REV',
                        help="measure this commit's code (exported with git archive into the "
                        'work folder, first on PYTHONPATH), not the working tree')
    parser.add_argument('--timeout', type=float, default=3600.0,
                        help='[s] a command still running after this fails (default 3600)')
    args = parser.parse_args(argv)
    known = {t.name for t in TIMED}
    unknown = [n for n in args.names if n not in known]
    if unknown:
        parser.error(f'unknown name {unknown[0]!r}; the names: {", ".join(sorted(known))}')
    if args.timeout <= 0:
        parser.error(f'--timeout {args.timeout:g}: must be > 0 s')
    return args


def chosen(args: argparse.Namespace) -> list[Timed]:
    if args.names:
        return [t for t in TIMED if t.name in args.names]
    return [t for t in TIMED if args.long or not t.long]


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    todo = chosen(args)
    if args.list:
        for t in TIMED:
            print(f"{t.name:34s} {t.doc:22s} {t.stated:28s} {'(long) ' * t.long}{t.run}")
        return 0
    from pendubot_lab.rig.isolation import claim_free_domain_id, localhost_only_env

    env = localhost_only_env(claim_free_domain_id())  # held while this script runs
    work = args.workdir or Path(tempfile.mkdtemp(prefix='docs_times_'))
    work.mkdir(parents=True, exist_ok=True)
    checkout = ROOT
    if args.commit is not None:
        try:
            checkout = export_commit(args.commit, work / 'checkout')
        except (ValueError, FileExistsError) as err:
            print(f'docs_times.py: error: --commit {args.commit}: {err}', file=sys.stderr)
            return 2
        env['PYTHONPATH'] = os.pathsep.join(
            [str(checkout / d) for d in PACKAGE_DIRS] + [env.get('PYTHONPATH', '')]).rstrip(
            os.pathsep)
    print(head(args.commit), flush=True)
    results: list[Measured] = []
    try:
        for timed in todo:
            print(f'{timed.name}: {timed.run}', flush=True)
            done = [m for m in results if m.timed.run == timed.run]
            results.append(replace(done[0], timed=timed) if done
                           else measure(timed, work, env, args.timeout, checkout))
            print(f'  {shown_time(results[-1].seconds)}, {results[-1].as_stated()}', flush=True)
            (work / 'docs_times.json').write_text(json.dumps(
                [{'name': m.timed.name, 'seconds': m.seconds, 'status': m.status,
                  'load': [m.load_before, m.load_after]} for m in results], indent=1) + '\n')
    finally:
        print('\n' + table(results), flush=True)
    failed = [m.timed.name for m in results if m.status]
    if args.workdir is None and not failed:
        shutil.rmtree(work, ignore_errors=True)
    else:
        print(f'\noutputs and logs (<name>.log) in {work}')
    if failed:
        print(f'failed: {", ".join(failed)}', file=sys.stderr)
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
