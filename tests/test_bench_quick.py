"""Smoke test of ``scripts/bench.py all --quick``: every section runs and reports sane numbers.

Speed is not asserted: it depends on the machine and on what else runs on it.
"""

import json
import math
import os
from pathlib import Path
import statistics
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.graph, pytest.mark.slow]

REPO_ROOT = Path(__file__).resolve().parents[1]
EXECUTORS = ('events', 'single')


def finite_positive(value: object) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


@pytest.fixture(scope='module')
def bench(tmp_path_factory) -> dict:
    """The JSON of one quick run of every section, and its printed tables."""
    out = tmp_path_factory.mktemp('bench') / 'bench.json'
    done = subprocess.run(
        [sys.executable, str(REPO_ROOT / 'scripts' / 'bench.py'), 'all', '--quick',
         '--json', str(out)],
        capture_output=True, text=True, timeout=540,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    data = json.loads(out.read_text())
    data['stdout'] = done.stdout
    return data


def test_every_section_prints_a_table_and_records_the_machine(bench: dict) -> None:
    assert bench['meta']['rmw'] and bench['meta']['cpus'] >= 1
    assert set(bench['sections']) == {'ring', 'lockstep', 'realtime', 'inprocess', 'breakdown',
                                      'view', 'learning'}
    for name in bench['sections']:
        assert f'== {name}: ' in bench['stdout']
        assert bench['sections'][name]['config']['quick'] is True


def test_ring_runs_every_executor_and_qos(bench: dict) -> None:
    ring = bench['sections']['ring']
    combos = {(row['executor'], row['reliability'], row['depth'], row['clock'], row['wire'])
              for row in ring['rows']}
    assert combos == {(e, r, d, False, False) for e in EXECUTORS
                      for r in ('reliable', 'best_effort') for d in (1, 10)} | {
        (e, 'reliable', 10, True, wire) for e in EXECUTORS  # the whole protocol, with /clock
        for wire in (False, True)}  # message objects, and the lab nodes' serialized bytes
    for row in ring['rows']:
        assert row['failed_runs'] == 0, row['runs']
        assert finite_positive(row['steps_per_s'])
        assert 0 < row['round_trip_us_median'] <= row['round_trip_us_max']
        assert all(run['steps'] == ring['config']['steps'] for run in row['runs'])


def test_lockstep_compares_the_graph_with_the_ring_per_executor(bench: dict) -> None:
    rows = bench['sections']['lockstep']['rows']
    assert {(row['loop'], row['executor']) for row in rows} == {
        (loop, e) for loop in ('ring', 'bytes ring', 'graph') for e in EXECUTORS} | {
        ('graph + recorder', EXECUTORS[0])}
    rings = {(row['loop'], row['executor']): row for row in rows if 'ring' in row['loop']}
    graphs = {row['executor']: row for row in rows if row['loop'] == 'graph'}
    for row in rows:
        assert row['failed_runs'] == 0, row['runs']
        assert finite_positive(row['steps_per_s'])
        assert row['real_time_factor'] == pytest.approx(row['steps_per_s'] / 500.0)
        assert 0 < row['round_trip_us_median'] <= row['round_trip_us_p99']
        if row['loop'] == 'graph':
            for ring, key in (('ring', 'ratio_to_ring'), ('bytes ring', 'ratio_to_bytes_ring')):
                assert row[key] == pytest.approx(
                    row['steps_per_s'] / rings[ring, row['executor']]['steps_per_s'])
            for node in ('sim', 'observer', 'controller'):
                assert 0 < row[f'cpu_pendubot_{node}'] < os.cpu_count()
            assert finite_positive(row['cpu_us_per_step'])
        if row['loop'] == 'graph + recorder':
            assert row['ratio_to_graph'] == pytest.approx(
                row['steps_per_s'] / graphs[row['executor']]['steps_per_s'])
            assert (row['ratio_to_graph_repeat_min'] <= row['ratio_to_graph_repeat_median']
                    <= row['ratio_to_graph_repeat_max'])
            assert 0 < row['cpu_recorder'] < os.cpu_count()
            # every recording holds every step from the recorder's join
            assert row['recordings_complete'] == f"{len(row['runs'])}/{len(row['runs'])}", \
                row['recording_problems']
            assert row['recorder_goal_met'] in ('yes', 'no')


def test_realtime_reports_rate_late_samples_latency_and_cpu(bench: dict) -> None:
    all_rows = bench['sections']['realtime']['rows']
    rows = [row for row in all_rows if row['nodes'] != 'bare ring']
    assert sorted(row['rate_hz'] for row in rows) == [500.0, 1000.0]
    # beside the graph, the bare ring paced at the same rates: what DDS alone loses
    rings = [row for row in all_rows if row['nodes'] == 'bare ring']
    assert sorted(row['rate_hz'] for row in rings) == [500.0, 1000.0]
    for ring in rings:
        assert ring['failed_runs'] == 0, ring['runs']
        assert 0 <= ring['late_percent'] <= 100
        run = ring['runs'][0]
        assert run['steps'] == round(3.0 * ring['rate_hz']) and 0 <= run['late'] <= run['steps']
        assert 0 < ring['latency_us_median'] <= ring['latency_us_p99']
    for row in rows:
        assert row['failed_runs'] == 0, row['runs']
        assert 0 < row['achieved_hz'] <= 1.05 * row['rate_hz']
        assert 0 <= row['late_percent'] <= 100
        assert row['meets_goal'] in ('yes', 'no')
        assert row['beside_ring'] in ('yes', 'no')  # its late share against the bare ring's
        assert len(row['late_repeats'].split(', ')) == len(row['runs'])
        lateness = row['lateness']  # the run with a recorder: late answers by cause
        assert lateness['samples'] > 0 and 0 <= lateness['late'] <= lateness['samples']
        assert sum(c['count'] for c in lateness['by_cause'].values()) == lateness['late']
        assert 0 < row['latency_us_median'] <= row['latency_us_p99']
        for node in ('sim', 'observer', 'controller'):
            assert 0 < row[f'cpu_pendubot_{node}'] < os.cpu_count()


def test_inprocess_reports_the_real_time_factor_and_the_ensemble_rates(bench: dict) -> None:
    row, single, double = bench['sections']['inprocess']['rows']
    assert finite_positive(row['real_time_factor'])
    assert row['samples'] == round(row['duration_s'] * row['rate_hz']) + 1
    assert row['catch_time_s'] is not None
    assert (single['workers'], double['workers']) == (1, 2)
    for r in (single, double):
        assert finite_positive(r['runs_per_s']) and finite_positive(r['real_time_factor'])
    assert double['speedup'] == pytest.approx(double['runs_per_s'] / single['runs_per_s'])


def test_learning_puts_an_env_step_beside_a_loop_sample(bench: dict) -> None:
    section = bench['sections']['learning']
    loop, env = section['rows']
    assert finite_positive(loop['us']) and finite_positive(env['us'])
    assert env['ratio'] == pytest.approx(statistics.median(section['config']['ratios']))
    assert any('median' in note for note in section['notes'])


def test_breakdown_gives_each_node_its_share_of_a_step(bench: dict) -> None:
    section = bench['sections']['breakdown']
    rows = {row['loop']: row for row in section['rows']}
    assert set(rows) == {'bare ring', 'lab sim + stand-ins', 'lab sim + lab observer',
                         'lab sim + lab controller', 'full graph'}
    for row in rows.values():
        assert row['failed_runs'] == 0, row['runs']
        assert finite_positive(row['steps_per_s'])
        assert row['us_per_step'] == pytest.approx(1e6 / row['steps_per_s'])
    assert {row.get('node') for row in rows.values()} == {
        None, 'sim', 'observer', 'controller', 'all three'}
    parts = [row['adds_us_per_step'] for row in rows.values()
             if row.get('node') in ('sim', 'observer', 'controller')]
    assert section['config']['predicted_us_per_step'] == pytest.approx(
        rows['bare ring']['us_per_step'] + sum(parts))


def test_view_compares_the_loop_with_and_without_a_connected_client(bench: dict) -> None:
    rows = {row['config']: row for row in bench['sections']['view']['rows']}
    lockstep = ('graph', 'graph + view', 'graph + view + client',
                'graph + view + client (scene only)')
    realtime = ('realtime graph', 'realtime graph + view + client')
    assert set(rows) == set(lockstep + realtime)
    for row in rows.values():
        assert row['failed_runs'] == 0, row['runs']
        assert finite_positive(row['steps_per_s'])
    for name in lockstep:
        row = rows[name]
        assert row['ratio_to_view'] == pytest.approx(
            row['steps_per_s'] / rows['graph + view']['steps_per_s'])
        assert row['late_percent'] == '-'
    for name in realtime:  # at the real-time rate: late samples, the rate kept
        row = rows[name]
        assert 0 < row['steps_per_s'] <= 1.05 * 500  # not lockstep's thousands
        assert row['ratio_to_graph'] == pytest.approx(
            row['steps_per_s'] / rows['realtime graph']['steps_per_s'])
        assert 0 <= row['late_percent_min'] <= row['late_percent'] <= row['late_percent_max']
        assert row['late_percent_max'] <= 100
        assert all(run['late_samples'] <= run['steps'] for run in row['runs'])
    for name in ('graph + view + client', 'graph + view + client (scene only)',
                 'realtime graph + view + client'):
        assert finite_positive(rows[name]['client_messages_per_s'])
        assert 0 < rows[name]['cpu_view'] < os.cpu_count()
    assert 0 < rows['graph + view']['cpu_view'] < os.cpu_count()
    # the scene alone: about 40 scenes a second and the time, not the rig's samples
    assert rows['graph + view + client (scene only)']['client_messages_per_s'] < 100
