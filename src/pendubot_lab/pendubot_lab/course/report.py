"""What ``lab check`` writes: ``report.md``, ``report.json`` and the check's figure
(``figure.png``), and the figure the law exercises draw (`trace_figure`).

Every criterion is written with its measured value (a distribution over the ensemble,
median [p5, p95] and the number of runs, or one number) beside its threshold and rule.
"""

from __future__ import annotations

from collections.abc import Sequence
import json
import math
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from pendubot_lab.course.grading import CheckResult, Criterion, Spread

REPORT_MD = 'report.md'
REPORT_JSON = 'report.json'
FIGURE = 'figure.png'
#: A series of a trace figure: (label, runs), each run (t (N,) [s], q1 error (N,) [deg]).
Series = tuple[str, Sequence[tuple[Sequence[float], Sequence[float]]]]


def _number(value: float) -> float | None:
    return None if math.isnan(value) else value


def criterion_json(c: Criterion) -> dict[str, Any]:
    measured: dict[str, Any]
    if isinstance(c.measured, Spread):
        measured = {'median': _number(c.measured.median), 'p5': _number(c.measured.p5),
                    'p95': _number(c.measured.p95), 'runs': c.measured.runs}
    else:
        measured = {'value': _number(float(c.measured))}
    return {'name': c.name, 'measured': measured, 'threshold': c.threshold, 'unit': c.unit,
            'rule': c.rule, 'passed': c.passed}


def result_json(result: CheckResult, submission: str, seconds: float) -> dict[str, Any]:
    """The layout of report.json."""
    return {'exercise': result.exercise, 'student': result.student, 'submission': submission,
            'passed': result.passed, 'criteria': [criterion_json(c) for c in result.criteria],
            'failing': [c.name for c in result.failing()], 'notes': list(result.notes),
            'seconds': round(seconds, 2)}


def _measured_text(c: Criterion) -> str:
    if isinstance(c.measured, Spread):
        m = c.measured
        return f'{m.median:.3g} [{m.p5:.3g}, {m.p95:.3g}] ({m.runs} runs)'
    return f'{float(c.measured):.3g}'


def result_markdown(result: CheckResult, submission: str, seconds: float,
                    figure: str | None) -> str:
    """The text of report.md."""
    verdict = 'PASS' if result.passed else 'FAIL'
    lines = [f'# {result.exercise}: {verdict}', '',
             f'Student `{result.student}`, submission `{submission}`, checked in '
             f'{seconds:.1f} s.', '',
             'Each measured value is median [p5, p95] over the ensemble of runs.', '',
             '| criterion | measured | threshold | rule | verdict |',
             '|---|---|---|---|---|']
    for c in result.criteria:
        lines.append(f'| {c.name} | {_measured_text(c)} {c.unit} | {c.threshold:g} {c.unit} '
                     f"| {c.rule} | {'pass' if c.passed else 'FAIL'} |")
    if result.notes:
        lines += ['', '## Notes', ''] + [f'- {note}' for note in result.notes]
    if figure is not None:
        lines += ['', f'![the runs]({figure})']
    return '\n'.join(lines) + '\n'


def write_report(result: CheckResult, output: Path, submission: str, seconds: float
                 ) -> list[Path]:
    """Write report.md, report.json and (if the check draws one) figure.png into
    ``output`` (created); the paths written."""
    output.mkdir(parents=True, exist_ok=True)
    written = []
    figure = None
    if result.figure is not None:
        result.figure(output / FIGURE)
        figure = FIGURE
        written.append(output / FIGURE)
    (output / REPORT_JSON).write_text(
        json.dumps(result_json(result, submission, seconds), indent=2) + '\n')
    (output / REPORT_MD).write_text(result_markdown(result, submission, seconds, figure))
    return [output / REPORT_MD, output / REPORT_JSON, *written]


def summary(result: CheckResult) -> str:
    """The lines ``lab check`` prints: the verdict, then each criterion."""
    head = f"{result.exercise} for {result.student}: {'PASS' if result.passed else 'FAIL'}"
    return '\n'.join([head, *(f'  {c.text()}' for c in result.criteria), *(
        f'  note: {n}' for n in result.notes)])


def trace_figure(path: Path, series: Sequence[Series], title: str,
                 limits: Sequence[tuple[float, str]] = (), ylabel: str = 'q1 error [deg]'
                 ) -> None:
    """Save a figure of q1's error over time, every run of each series (one colour per
    series); ``limits``: horizontal lines (value [deg], label) drawn +-value."""
    fig = Figure(figsize=(9, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    colours = ('tab:blue', 'tab:red', 'tab:green', 'tab:purple')
    for (label, runs), colour in zip(series, colours, strict=False):
        for i, (t, e) in enumerate(runs):
            ax.plot(t, e, color=colour, lw=0.8, alpha=0.7, label=label if i == 0 else None)
    for value, label in limits:
        for sign in (1.0, -1.0):
            ax.axhline(sign * value, color='k', ls=':', lw=0.8,
                       label=label if sign > 0 else None)
    ax.set_xlabel('t [s]')
    ax.set_ylabel(ylabel)
    ax.set_ylim(-20.0, 20.0)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
