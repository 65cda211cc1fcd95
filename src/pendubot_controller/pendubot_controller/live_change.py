"""Settings changes of a running supervisor, their work done off the sample path; free of ROS.

A change of the balance law, its parameters, the target or the gains needs work: a law
built or designed again (the example LQR law solves a Riccati equation, 13 ms median and
up to 120 ms on a loaded 2-core machine, while a sample has 2 ms). `LiveChanges` does that
work on a thread of its own (`Supervisor.prepare`'s job) and commits the result at a sample
boundary (`at_sample`, which the loop calls before each sample): the loop never waits for
it. Any other change (the disturbance, the swing-up's settings, ...) costs less than a
sample and is made at once. So is every change while the loop is not running
(``running=False``), when nothing can wait for it.

Requests made while a change is being prepared are gathered: the newest settings asked
for are committed next, so the supervisor ends with the last settings asked for, in order.
A prepared change whose job fails (a law that does not build for the new values) changes
nothing; `at_sample` returns the reason, for the node to report and to set its parameters
back.

The worker thread holds Python's GIL while it works; the loop's thread gets it back within
the interpreter's switch interval (`SWITCH_INTERVAL`, which the node sets; Python's default
is 5 ms, 2.5 samples at 500 Hz).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import fields
from typing import TypeVar

from pendubot_controller.settings import SupervisorSettings
from pendubot_controller.supervisor import Supervisor

T = TypeVar('T')
#: [s] the switch interval the controller node runs with (sys.setswitchinterval).
SWITCH_INTERVAL = 0.0005
#: The settings whose change needs work: the gains, the law's context, the law itself, a
#: swing-up not built yet.
WORK_SETTINGS = frozenset({'integrator_mode', 'law_params', 'target_q1', 'gain_source',
                           'swing_up_method'})


def differences(wanted: SupervisorSettings, current: SupervisorSettings) -> dict[str, object]:
    """name -> wanted value of each setting in which ``wanted`` differs from ``current``."""
    return {f.name: getattr(wanted, f.name) for f in fields(wanted)
            if getattr(wanted, f.name) != getattr(current, f.name)}


class LiveChanges:
    """Brings a running supervisor to the settings asked for (module docstring)."""

    def __init__(self, supervisor: Supervisor) -> None:
        self.supervisor = supervisor
        self.wanted = supervisor.settings
        self._job: Future | None = None
        self._pool: ThreadPoolExecutor | None = None
        #: Prepared changes committed at a sample boundary, and those whose job failed.
        self.committed = 0
        self.failed = 0

    @property
    def pending(self) -> bool:
        """A change is being prepared or waits for its sample boundary."""
        return self._job is not None

    @property
    def ready(self) -> bool:
        """A prepared change waits for its sample boundary (or its job failed)."""
        return self._job is not None and self._job.done()

    def request(self, wanted: SupervisorSettings, running: bool = True) -> None:
        """Ask for the settings ``wanted`` (valid: the node checked them). ValueError from
        `Supervisor.prepare` only for settings that were not checked."""
        self.wanted = wanted
        if self._job is not None:
            return  # committed after the one being prepared (at_sample)
        changes = differences(wanted, self.supervisor.settings)
        if not changes:
            return
        if not running or not WORK_SETTINGS.intersection(changes):
            self.supervisor.configure(**changes)
            return
        self._job = self.off_loop(self.supervisor.prepare(**changes))

    def off_loop(self, work: Callable[..., T], *args: object) -> Future[T]:
        """Run ``work(*args)`` on the worker thread, after what is queued there: e.g. a log
        line (rclpy's logger reads its caller's source file for every line, 15 ms on a
        loaded 2-core machine)."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix='live_change')
        return self._pool.submit(work, *args)

    def at_sample(self) -> str | None:
        """At a sample boundary, before the sample: commit a change that is ready (then
        start on any asked for since). The reason, if a prepared change failed (nothing
        changed); else None. Quick: a look at the job, and the commit when it is done."""
        job = self._job
        if job is None or not job.done():
            return None
        self._job = None
        error = job.exception()
        if error is None:
            self.supervisor.commit(job.result())
            self.committed += 1
        else:  # whatever a law of one's own raised: the change is not made
            self.failed += 1
            self.wanted = self.supervisor.settings
        self.request(self.wanted)
        return None if error is None else f'{type(error).__name__}: {error}'

    def finish(self) -> None:
        """Commit what is pending now, waiting for its job (the loop has stopped)."""
        while self._job is not None:
            self._job.exception()
            self.at_sample()

    def close(self) -> None:
        """Stop the worker thread (a job running ends first; nothing more is committed)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._job = None
