"""The progress bar of the experiment and the scorecard, without ROS: what it prints."""

from __future__ import annotations

import pytest

from pendubot_lab.loop.progress_bar import ProgressBar, format_left


@pytest.mark.parametrize(('seconds', 'text'), [
    (12.4, '~12 s left'), (59.6, '~1 min 00 s left'), (65.0, '~1 min 05 s left'),
    (-3.0, '~0 s left'),
])
def test_the_time_left_reads_in_minutes_and_seconds(seconds: float, text: str) -> None:
    assert format_left(seconds) == text


def test_the_bar_counts_in_process_and_graph_runs_and_ends_full(
        capsys: pytest.CaptureFixture[str]) -> None:
    bar = ProgressBar(2, 10.0, width=10, graph_runs=1)
    bar.start('linear #0')
    bar.finish_one()
    bar.finish_one()
    bar.start('linear #0 graph')
    bar.show(4.0, force=True)
    bar.finish_graph_run()
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith('[----------] 0/2 in-process, 0/1 graph  linear #0')
    assert '4.0/10 s' in lines[-2] and 'left' in lines[-2]
    assert lines[-1].startswith('[##########] 2/2 in-process, 1/1 graph  linear #0 graph')
    assert 'done' in lines[-1]
