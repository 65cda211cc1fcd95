"""Smoke test of ``scripts/bench.py ring --quick``: it runs and reports sane numbers.

Speed is not asserted: it depends on the machine and on what else runs on it.
"""

import json
import math
from pathlib import Path
import subprocess
import sys

REPO_ROOT = Path(__file__).resolve().parents[1]


def test_ring_quick_writes_sane_json(tmp_path):
    out = tmp_path / 'bench.json'
    done = subprocess.run(
        [sys.executable, str(REPO_ROOT / 'scripts' / 'bench.py'), 'ring', '--quick',
         '--json', str(out)],
        capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert 'steps/s' in done.stdout

    data = json.loads(out.read_text())
    assert data['meta']['rmw']
    ring = data['sections']['ring']
    assert ring['config']['quick'] is True
    combos = {(row['executor'], row['reliability'], row['depth']) for row in ring['rows']}
    assert combos == {(e, r, d) for e in ('single', 'events')
                      for r in ('reliable', 'best_effort') for d in (1, 10)}
    for row in ring['rows']:
        assert row['failed_runs'] == 0, row['runs']
        assert math.isfinite(row['steps_per_s']) and row['steps_per_s'] > 0
        assert 0 < row['round_trip_us_median'] <= row['round_trip_us_max']
        assert all(run['steps'] == ring['config']['steps'] for run in row['runs'])
