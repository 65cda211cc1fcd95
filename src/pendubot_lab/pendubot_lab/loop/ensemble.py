"""Ensembles of perturbed runs, their statistics, and the executors that run them.

A quantised closed loop is sensitive to its start: moving the initial angle by 1e-9 rad
changes the steady-state error of the conditional integrator by tens of percent. One run
is one draw from a distribution, so every experiment case runs an ensemble:

- run 0 is the unperturbed run (the thesis run);
- run i > 0 moves the initial angles within their quantisation cell and the encoders'
  zero within one count: ``x0 angle += d``, ``encoder zero = x0 angle + z``, with d and z
  (2,) each drawn uniformly from (-1/2, 1/2) encoder count by a PCG64 generator seeded
  with ``(seed, i)`` (the same draws on any machine).

Runs go through a `concurrent.futures.Executor`: a local process pool over the machine's
cores by default, or a Dask distributed cluster (`lab_executor`). Each run is a pure
function of its configuration and the per-sample maths is bit-reproducible, so the
results do not depend on which executor or worker ran them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass, replace
import math
import multiprocessing
import os
from typing import Any, TypeVar

from distributed import Client
import numpy as np

from pendubot_lab.loop.closed_loop import LoopConfig
from pendubot_model.run_defaults import ENCODER_COUNTS_PER_REV

#: Seed of the ensembles' perturbations (the thesis's year).
ENSEMBLE_SEED = 2004
#: Encoder resolution [counts/rev] that scales the perturbation when sensing is exact.
PERTURBATION_COUNTS = ENCODER_COUNTS_PER_REV

T = TypeVar('T')
R = TypeVar('R')


@dataclass(frozen=True)
class Perturbation:
    """What run i changes: start (2,) added to the initial (q1, q2) [rad]; encoder_zero
    (2,) the encoders' zero relative to the (moved) initial angles [rad]."""

    start: tuple[float, float]
    encoder_zero: tuple[float, float]


def perturbation(run: int, counts_per_rev: int | None = PERTURBATION_COUNTS,
                 seed: int = ENSEMBLE_SEED) -> Perturbation:
    """The perturbation of run ``run`` (>= 0); run 0 has none. Each component lies in
    (-1/2, 1/2) count of a ``counts_per_rev`` encoder (the lab's when sensing is exact)."""
    if isinstance(run, bool) or not isinstance(run, int) or run < 0:
        raise ValueError(f'run must be a non-negative integer, got {run!r}')
    if run == 0:
        return Perturbation((0.0, 0.0), (0.0, 0.0))
    resolution = 2.0 * math.pi / (counts_per_rev or PERTURBATION_COUNTS)
    d = np.random.default_rng([seed, run]).random(4) - 0.5
    return Perturbation((float(d[0] * resolution), float(d[1] * resolution)),
                        (float(d[2] * resolution), float(d[3] * resolution)))


def perturbed(config: LoopConfig, run: int, seed: int = ENSEMBLE_SEED) -> LoopConfig:
    """``config`` with the start and encoder zero of run ``run`` (run 0: unchanged)."""
    p = perturbation(run, config.counts_per_rev, seed)
    if run == 0:
        return config
    q1, w1, q2, w2 = config.x0
    return replace(config, x0=(q1 + p.start[0], w1, q2 + p.start[1], w2),
                   encoder_zero_offset=(config.encoder_zero_offset[0] + p.encoder_zero[0],
                                        config.encoder_zero_offset[1] + p.encoder_zero[1]))


# ------------------------------------------------------------------------ statistics
def distribution(values: Sequence[float | None]) -> dict[str, Any]:
    """Statistics of one metric over an ensemble.

    ``{'median', 'p5', 'p95', 'min', 'max', 'values'}``: values has one entry per run in
    run order (None where the metric is undefined for that run, e.g. never settled); the
    statistics are over the defined values (linear-interpolation percentiles), None if
    there are none.
    """
    clean = [None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)
             for v in values]
    defined = np.array([v for v in clean if v is not None], dtype=float)
    if defined.size == 0:
        stats = dict.fromkeys(('median', 'p5', 'p95', 'min', 'max'))
    else:
        p5, median, p95 = np.percentile(defined, (5.0, 50.0, 95.0))
        stats = {'median': float(median), 'p5': float(p5), 'p95': float(p95),
                 'min': float(defined.min()), 'max': float(defined.max())}
    return {**stats, 'values': clean}


def median_run(values: Sequence[float | None]) -> int:
    """Index of the run whose value is the (lower) median of the defined values.

    Runs with an undefined value count as the largest. With an even count the lower of
    the two middle runs is taken, so the result is always one of the runs.
    """
    order = sorted(range(len(values)), key=lambda i: _undefined_last(values[i]))
    return order[(len(order) - 1) // 2]


def _undefined_last(value: float | None) -> tuple[bool, float]:
    return (value is None or math.isnan(value), value or 0.0)


# ------------------------------------------------------------------------- executors
@contextmanager
def lab_executor(workers: int | None = None, dask_scheduler: str | None = None
                 ) -> Iterator[Executor]:
    """An executor for independent runs.

    dask_scheduler: address of a Dask distributed scheduler (e.g. ``tcp://host:8786``);
    the runs then go to its workers (which must have this lab installed). Otherwise a
    local process pool with ``workers`` processes (default: the machine's cores), started
    with 'spawn' so a process that already runs ROS threads forks nothing of them.
    """
    if dask_scheduler:
        with Client(dask_scheduler) as client:
            yield client.get_executor()
        return
    count = workers or os.cpu_count() or 1
    if count < 1:
        raise ValueError(f'workers must be at least 1, got {workers!r}')
    with ProcessPoolExecutor(count, mp_context=multiprocessing.get_context('spawn')) as pool:
        yield pool


def map_runs(fn: Callable[[T], R], items: Iterable[T], executor: Executor | None = None,
             progress: Callable[[int, int], None] | None = None) -> list[R]:
    """[fn(item) for item in items], each run on ``executor`` (in this process if None).

    The results keep the order of ``items``, whichever finishes first; progress(done,
    total) is called after each. The first exception of a run is raised (the others are
    cancelled).
    """
    items = list(items)
    total = len(items)
    if executor is None:
        results = []
        for done, item in enumerate(items, 1):
            results.append(fn(item))
            if progress is not None:
                progress(done, total)
        return results
    futures: dict[Future, int] = {executor.submit(fn, item): i for i, item in
                                  enumerate(items)}
    out: list[Any] = [None] * total
    try:
        for done, future in enumerate(as_completed(futures), 1):
            out[futures[future]] = future.result()
            if progress is not None:
                progress(done, total)
    finally:
        for future in futures:
            future.cancel()
    return out
