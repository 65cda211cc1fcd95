"""Checking submissions with a time limit, one or a roster of them (``lab check``, ``lab
grade``).

`check_job` runs one check in this process and writes its report; `check_limited` runs
it in a process of its own, stopped after a time limit (a submission that hangs is graded
as a fail with that reason; one that raises, a fail with the error). `read_roster` reads a
roster CSV (columns ``student`` and, optionally, ``submission``, relative to the
submissions folder; without one the student's ``<id>.py``, ``<id>.yaml`` or ``<id>/``
there): a row with a bad student id, or that names no submission, is refused with the
reason and the others are graded. `grade` checks every good row on ``workers`` local
processes or a Dask cluster, with a progress bar, and writes ``grades.csv``.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import csv
from dataclasses import dataclass
import multiprocessing
from pathlib import Path
import time
from typing import Any

from pendubot_lab.course.exercises import exercise
from pendubot_lab.course.grading import CheckOptions, SubmissionError
from pendubot_lab.course.report import result_json, summary, write_report
from pendubot_lab.course.student_rig import check_student_id, student_rig
from pendubot_lab.loop.progress_bar import ProgressBar

#: [s] a check taking longer is stopped and graded as a fail.
TIME_LIMIT = 300.0
#: Exit status / grade per outcome.
EXIT = {'pass': 0, 'fail': 1, 'error': 2}
GRADES_CSV = 'grades.csv'
GRADE_COLUMNS = ('student', 'submission', 'grade', 'failing', 'reason', 'seconds')


@dataclass(frozen=True)
class Job:
    """One check: exercise id, submission path, student id, course secret, runs, output
    folder of its report (None: none written)."""

    exercise: str
    submission: str
    student: str
    secret: str
    runs: int
    output: str | None = None


def check_job(job: Job) -> dict[str, Any]:
    """Run ``job`` here: {'status': 'pass' | 'fail' | 'error', 'reason', 'summary',
    'report' (report.json's content or None), 'seconds'}; writes the report if asked."""
    started = time.monotonic()
    rig = student_rig(job.student, job.secret)
    try:
        result = exercise(job.exercise).check(Path(job.submission), rig,
                                              CheckOptions(runs=job.runs))
    except SubmissionError as err:
        return {'status': 'error', 'reason': f'the submission does not load: {err}',
                'summary': '', 'report': None, 'seconds': time.monotonic() - started}
    except Exception as err:  # noqa: BLE001 - a student's law may raise anything
        return {'status': 'fail', 'reason': f'the check stopped: {type(err).__name__}: {err}',
                'summary': '', 'report': None, 'seconds': time.monotonic() - started}
    seconds = time.monotonic() - started
    if job.output is not None:
        write_report(result, Path(job.output), job.submission, seconds)
    failing = result.failing()
    reason = '; '.join(c.text() for c in failing)
    return {'status': 'pass' if result.passed else 'fail', 'reason': reason,
            'summary': summary(result), 'report': result_json(result, job.submission, seconds),
            'seconds': seconds}


def _child(job: Job, conn: Any) -> None:
    conn.send(check_job(job))
    conn.close()


def check_limited(job: Job, time_limit: float = TIME_LIMIT) -> dict[str, Any]:
    """`check_job` in a process of its own, stopped after ``time_limit`` s (then a fail
    saying so)."""
    context = multiprocessing.get_context('spawn')
    receive, send = context.Pipe(duplex=False)
    process = context.Process(target=_child, args=(job, send), daemon=True)
    started = time.monotonic()
    process.start()
    send.close()
    try:
        if receive.poll(time_limit):
            return dict(receive.recv())
        reason = f'stopped after the time limit of {time_limit:g} s (the submission hangs?)'
    except EOFError:
        reason = f'the check process died (exit code {process.exitcode})'
    finally:
        if process.is_alive():
            process.kill()
        process.join()
        receive.close()
    return {'status': 'fail', 'reason': reason, 'summary': '', 'report': None,
            'seconds': time.monotonic() - started}


@dataclass(frozen=True)
class RosterRow:
    """A roster row: the student, the submission (None: refused) and why it is refused."""

    student: str
    submission: Path | None
    refused: str = ''


def _find_submission(student: str, folder: Path) -> Path | None:
    for candidate in (folder / f'{student}.yaml', folder / f'{student}.yml',
                      folder / f'{student}.py', folder / student):
        if candidate.exists():
            return candidate
    return None


def read_roster(path: Path, submissions: Path) -> list[RosterRow]:
    """The rows of the roster CSV ``path`` (ValueError if it cannot be read or has no
    ``student`` column)."""
    try:
        with path.open(newline='', encoding='utf-8') as f:
            rows = list(csv.DictReader(f))
            columns = rows[0].keys() if rows else ()
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ValueError(f'roster {str(path)!r} is not readable: {err}') from err
    if rows and 'student' not in columns:
        raise ValueError(f'roster {str(path)!r} has no column "student" (columns: '
                         f'{list(columns)})')
    out = []
    for number, row in enumerate(rows, start=2):
        student = (row.get('student') or '').strip()
        try:
            check_student_id(student)
        except ValueError as err:
            out.append(RosterRow(student, None, f'line {number}: {err}'))
            continue
        named = (row.get('submission') or '').strip()
        found = (submissions / named) if named else _find_submission(student, submissions)
        if found is None or not found.exists():
            where = f'{named!r} is not in {str(submissions)!r}' if named else \
                f'no {student}.yaml, .py or folder in {str(submissions)!r}'
            out.append(RosterRow(student, None, f'line {number}: names no submission '
                                 f'({where})'))
            continue
        out.append(RosterRow(student, found))
    return out


def _submission_spec(path: Path) -> Path:
    """A student's folder holds the exercise's one .yaml or .py."""
    if not path.is_dir():
        return path
    files = sorted([*path.glob('*.yaml'), *path.glob('*.yml')]) or sorted(path.glob('*.py'))
    return files[0] if len(files) == 1 else path


def grade(exercise_id: str, rows: list[RosterRow], secret: str, output: Path, runs: int,
          workers: int = 1, dask_scheduler: str | None = None,
          time_limit: float = TIME_LIMIT) -> list[dict[str, Any]]:
    """Check every good row and write ``output/grades.csv`` (and each student's report in
    ``output/<student>/``); the grade rows, in roster order."""
    exercise(exercise_id)
    output.mkdir(parents=True, exist_ok=True)
    good = [r for r in rows if r.submission is not None]
    jobs = [Job(exercise_id, str(_submission_spec(r.submission)), r.student, secret, runs,
                str(output / r.student)) for r in good if r.submission is not None]
    bar = ProgressBar(len(jobs), 0.0)
    bar.start(f'grading {exercise_id}')

    def one(job: Job) -> dict[str, Any]:
        outcome = check_limited(job, time_limit)
        bar.finish_one()
        return outcome

    if dask_scheduler:
        outcomes = _grade_on_dask(jobs, dask_scheduler, time_limit, bar)
    else:
        with ThreadPoolExecutor(max(1, workers)) as pool:
            outcomes = list(pool.map(one, jobs))
    by_student = {job.student: o for job, o in zip(jobs, outcomes, strict=True)}
    table = []
    for row in rows:
        if row.submission is None:
            table.append({'student': row.student, 'submission': '', 'grade': 'refused',
                          'failing': '', 'reason': row.refused, 'seconds': ''})
            continue
        o = by_student[row.student]
        report = o['report'] or {}
        table.append({'student': row.student, 'submission': str(row.submission),
                      'grade': o['status'], 'failing': ';'.join(report.get('failing', [])),
                      'reason': o['reason'], 'seconds': f"{o['seconds']:.1f}"})
    with (output / GRADES_CSV).open('w', newline='', encoding='utf-8') as f:
        writer = csv.DictWriter(f, GRADE_COLUMNS)
        writer.writeheader()
        writer.writerows(table)
    return table


def _grade_on_dask(jobs: list[Job], address: str, time_limit: float, bar: ProgressBar
                   ) -> list[dict[str, Any]]:
    """Each job on a Dask worker (which must have the lab installed), waited for at most
    ``time_limit`` s each."""
    from distributed import Client
    from distributed import TimeoutError as DaskTimeout

    outcomes = []
    with Client(address) as client:
        futures = [client.submit(check_job, job, pure=False) for job in jobs]
        for future in futures:
            try:
                outcomes.append(future.result(timeout=time_limit))
            except DaskTimeout:
                future.cancel()
                outcomes.append({'status': 'fail', 'reason': 'stopped after the time limit '
                                 f'of {time_limit:g} s', 'summary': '', 'report': None,
                                 'seconds': time_limit})
            bar.finish_one()
    return outcomes
