"""What a study wrote into its output folder, and what was there before it and is not its.

An output folder (``--output``) may hold the files of earlier runs: another ``--law``'s
case, a recording from the graph where this run stayed in-process, a figure this run could
not draw. `Snapshot` notes each entry's modification time and size before a run;
`Snapshot.changes` compares them afterwards, so a tool can say exactly which files the run
wrote and which it left as they were. `figures_not_drawn` says why a figure of the thesis
experiment was not drawn. No ROS.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

#: The file every case of a study keeps (`experiment_runs.CaseEnsemble.save`): its name
#: tells the cases an earlier run left.
ENSEMBLE_SUFFIX = '_ensemble.npz'


def entries(folder: Path) -> dict[str, tuple[int, int]]:
    """name -> (modification time [ns], size [bytes]) of each file in ``folder``; a
    directory (a recording's bag) counts by its newest file and its total size."""
    if not folder.is_dir():
        return {}
    found = {}
    for path in folder.iterdir():
        if path.is_dir():
            files = [f.stat() for f in path.rglob('*') if f.is_file()]
            found[path.name + '/'] = (max((s.st_mtime_ns for s in files), default=0),
                                      sum(s.st_size for s in files))
        else:
            stat = path.stat()
            found[path.name] = (stat.st_mtime_ns, stat.st_size)
    return found


@dataclass(frozen=True)
class Changes:
    """written: entries new or changed since the snapshot; left: entries there before and
    untouched (names sorted; a directory's name ends with ``/``)."""

    written: tuple[str, ...]
    left: tuple[str, ...]


@dataclass(frozen=True)
class Snapshot:
    """The entries of ``folder`` at one moment (`entries`)."""

    folder: Path
    before: Mapping[str, tuple[int, int]]

    @classmethod
    def take(cls, folder: Path | str) -> Snapshot:
        return cls(Path(folder), entries(Path(folder)))

    def changes(self) -> Changes:
        """What differs in the folder now from the snapshot."""
        now = entries(self.folder)
        written = sorted(name for name, seen in now.items() if self.before.get(name) != seen)
        left = sorted(name for name in now if name not in written)
        return Changes(tuple(written), tuple(left))


def figures_not_drawn(figures: Mapping[str, tuple[Sequence[str], int, str]],
                      keys: Iterable[str]) -> dict[str, list[str]]:
    """figure stem -> the case keys it needs that ``keys`` (the cases run) lack, for each
    figure of ``figures`` (stem -> (case keys, joint, title), as `experiment.FIGURES`) that
    cannot be drawn: a figure is drawn only with all its cases."""
    have = set(keys)
    return {stem: [k for k in needed if k not in have]
            for stem, (needed, _joint, _title) in figures.items()
            if not set(needed) <= have}


def figure_report(written: Sequence[str], missing: Mapping[str, Sequence[str]]) -> str:
    """One sentence on the figures: which were written (``written``: the entries the run
    wrote) and, for each one not drawn, the cases it lacked (``missing``, as
    `figures_not_drawn` gives it)."""
    drawn = [name for name in written if name.endswith('.png')]
    said = f"figures {', '.join(drawn)}" if drawn else 'no figure'
    if missing:
        why = '; '.join(f"{stem}.png needs {', '.join(lacking)}"
                        for stem, lacking in missing.items())
        said += f' (a figure needs all its cases: {why})'
    return said



def case_of(name: str, keys: Iterable[str]) -> str | None:
    """The case key of the file ``name``: the longest of ``keys`` that ``name`` starts with,
    followed by ``.``, ``_`` or ``/`` (so ``linear_dist.csv`` is not linear's); None if
    none."""
    return next((k for k in sorted(keys, key=len, reverse=True)
                 if name.startswith(k) and name[len(k):len(k) + 1] in ('.', '_', '/')), None)


def saved_cases(names: Iterable[str]) -> list[str]:
    """The case keys of the ``<key>_ensemble.npz`` files among ``names``."""
    return [n[:-len(ENSEMBLE_SUFFIX)] for n in names if n.endswith(ENSEMBLE_SUFFIX)]


def by_case(written: Sequence[str], keys: Sequence[str]) -> tuple[list[str], list[str]]:
    """``written`` told per case: the names of no case (`case_of`) as they are, then one
    entry per set of cases with the same files, e.g. ``'<case>.csv, <case>_ensemble.npz
    for linear, integral'``."""
    files: dict[str, list[str]] = {}
    others = []
    for name in written:
        key = case_of(name, keys)
        if key is None:
            others.append(name)
        else:
            files.setdefault(key, []).append('<case>' + name[len(key):])
    groups: dict[tuple[str, ...], list[str]] = {}
    for key in keys:
        if key in files:
            groups.setdefault(tuple(files[key]), []).append(key)
    return others, [f"{', '.join(suffixes)} for {', '.join(cases)}"
                    for suffixes, cases in groups.items()]


def report_lines(folder: Path | str, changes: Changes, keys: Sequence[str] = (),
                 missing: Mapping[str, Sequence[str]] | None = None,
                 inputs: Iterable[str] = ()) -> list[str]:
    """What a tool prints when done: the files written to ``folder``, the files of the
    cases ``keys`` told per case (`by_case`), figures by name (with ``missing``, the
    figures not drawn and why: `figure_report`); then the entries there before that the
    run left as they were, but for its ``inputs`` (what ``--replot`` read)."""
    others, per_case = by_case([n for n in changes.written if not n.endswith('.png')], keys)
    lines = [f'wrote {folder}: ' + ('; '.join([', '.join(others)] * bool(others) + per_case)
                                    or 'nothing')]
    if missing is not None:
        lines.append(f'  and {figure_report(changes.written, missing)}')
    left = [n for n in changes.left if n not in set(inputs)]
    if left:
        others, per_case = by_case(left, saved_cases(left))
        lines.append('  left as they were (not from this run): '
                     + '; '.join([', '.join(others)] * bool(others) + per_case))
    return lines
