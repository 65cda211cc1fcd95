"""Ensembles: the perturbations, their statistics, and the same bits on every executor."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
import math

import numpy as np
import pytest

from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.loop.ensemble import (
    distribution,
    lab_executor,
    map_runs,
    median_run,
    perturbation,
    perturbed,
)
from pendubot_lab.studies.experiment import THESIS_CASES
from pendubot_lab.studies.experiment_runs import members, run_member
from pendubot_model.model import HANGING
from pendubot_sim.encoders import Encoders

HALF_COUNT = math.pi / 1250


def test_run_0_is_the_unperturbed_run() -> None:
    config = LoopConfig(duration=1.0)
    assert perturbed(config, 0) is config
    assert perturbation(0).start == (0.0, 0.0) == perturbation(0).encoder_zero


def test_perturbations_lie_within_half_a_count_and_are_seeded() -> None:
    draws = [perturbation(i) for i in range(1, 200)]
    values = np.array([p.start + p.encoder_zero for p in draws])
    assert np.all(np.abs(values) < HALF_COUNT)
    assert np.all(values.max(axis=0) > 0.8 * HALF_COUNT)  # the whole cell is used
    assert np.all(values.min(axis=0) < -0.8 * HALF_COUNT)
    assert perturbation(5) == perturbation(5)
    assert perturbation(5) != perturbation(6)
    assert perturbation(5, seed=1) != perturbation(5)
    assert np.all(np.abs(np.array(perturbation(3, 5000).start)) < math.pi / 5000)
    with pytest.raises(ValueError):
        perturbation(-1)


def test_a_perturbed_start_reads_within_one_count_of_hanging() -> None:
    for run in range(1, 20):
        c = perturbed(LoopConfig(duration=1.0), run)
        p = perturbation(run)
        assert c.x0[0] == HANGING[0] + p.start[0] and c.x0[2] == HANGING[1] + p.start[1]
        enc = Encoders(1250, (c.x0[0] + c.encoder_zero_offset[0],
                              c.x0[2] + c.encoder_zero_offset[1]))
        y = enc.read(c.x0[0], c.x0[2])
        assert abs(y[0] - HANGING[0]) < 2 * HALF_COUNT
        assert abs(y[1] - HANGING[1]) < 2 * HALF_COUNT


def test_perturbed_runs_differ_but_each_is_repeatable() -> None:
    base = LoopConfig(duration=3.0)
    digests = [simulate(perturbed(base, i)).digest() for i in range(3)]
    assert len(set(digests)) == 3
    assert simulate(perturbed(base, 2)).digest() == digests[2]


def test_distribution_of_values_with_undefined_runs() -> None:
    d = distribution([3.0, None, 1.0, float('nan'), 2.0])
    assert d['values'] == [3.0, None, 1.0, None, 2.0]
    assert (d['median'], d['min'], d['max']) == (2.0, 1.0, 3.0)
    assert d['p5'] == pytest.approx(np.percentile([1, 2, 3], 5))
    assert d['p95'] == pytest.approx(np.percentile([1, 2, 3], 95))
    assert distribution([None, None])['median'] is None


def test_median_run_is_one_of_the_runs() -> None:
    assert median_run([5.0, 1.0, 3.0]) == 2
    assert median_run([4.0, 1.0, 3.0, 2.0]) == 3  # the lower middle value, 2.0
    assert median_run([None, 1.0, 2.0]) == 2


def test_map_runs_keeps_order_reports_progress_and_raises() -> None:
    seen = []
    with ThreadPoolExecutor(3) as pool:
        out = map_runs(lambda x: x * x, range(10), pool, lambda d, n: seen.append((d, n)))
    assert out == [x * x for x in range(10)]
    assert seen[-1] == (10, 10) and len(seen) == 10
    assert map_runs(str, [1, 2]) == ['1', '2']
    with pytest.raises(ZeroDivisionError):
        map_runs(lambda x: 1 / x, [1, 0, 2])


@pytest.fixture(scope='module')
def jobs() -> list:
    case = THESIS_CASES[3]  # conditional mu = 0.25 with the disturbance
    return [(m, 4.0) for m in members(case, 4)] + [
        (m, 4.0) for m in members(replace(THESIS_CASES[2], counts=5000), 2)]


@pytest.mark.graph
def test_local_pool_gives_the_same_bits_as_this_process(jobs) -> None:
    here = [run_member(j).digest for j in jobs]
    with lab_executor(workers=2) as pool:
        assert [o.digest for o in map_runs(run_member, jobs, pool)] == here
    assert len(set(here)) == len(here)


@pytest.mark.graph
def test_dask_cluster_gives_the_same_bits_as_the_local_pool(jobs) -> None:
    distributed = pytest.importorskip('distributed')
    with lab_executor(workers=2) as pool:
        local = [o.digest for o in map_runs(run_member, jobs, pool)]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host='127.0.0.1') as cluster:
        with lab_executor(dask_scheduler=cluster.scheduler_address) as executor:
            remote = [o.digest for o in map_runs(run_member, jobs, executor)]
    assert remote == local
