"""Waiting on a condition, with a budget in wall-clock seconds, and reading a process's output.

Every wait of the tests is on a condition with a budget sized for a loaded machine, never a
fixed sleep sized for a fast one.
"""

from __future__ import annotations

from collections.abc import Callable
import re
import subprocess
import time

#: [s] `wait_until` looks this often when it is given no step.
POLL_INTERVAL = 0.05


def wait_until(done: Callable[[], object], timeout: float,
               step: Callable[[], object] | None = None) -> bool:
    """Poll ``done()`` until it holds or ``timeout`` s (monotonic wall clock) have passed;
    returns whether it holds (look once more at the end, so a late success counts).

    Between looks, ``step()`` is called (e.g. spinning a probe for a few ms), or without one
    the thread sleeps `POLL_INTERVAL`. Use as ``assert wait_until(...), 'what was awaited'``.
    """
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() >= deadline:
            return bool(done())
        if step is None:
            time.sleep(POLL_INTERVAL)
        else:
            step()
    return True


def after(seconds: float) -> Callable[[], bool]:
    """A condition that holds once ``seconds`` (monotonic wall clock) from now have passed:
    to spin or poll for a while with `wait_until` or a probe's ``spin_until``."""
    until = time.monotonic() + seconds
    return lambda: time.monotonic() >= until


def read_until(proc: subprocess.Popen, pattern: str | Callable[[str], bool],
               timeout: float) -> list[str]:
    """The lines of ``proc``'s (text) output up to and with the first that matches ``pattern``
    (a regular expression searched in the line, or a predicate of the line).

    AssertionError, with the last lines read, if the output ends first or no line matched
    within ``timeout`` s. The budget is checked after each line: a process that prints
    nothing at all is caught by the session's timeout instead.
    """
    matches = pattern if callable(pattern) else lambda line: re.search(pattern, line)
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            raise AssertionError(f'the output ended before a line matching {pattern!r}: '
                                 f'{lines[-20:]}')
        lines.append(line)
        if matches(line):
            return lines
    raise AssertionError(f'no line matching {pattern!r} within {timeout} s: {lines[-20:]}')
