"""The rig is never stuck: a disturbed arm comes to rest and is thrown again, and whatever
lasts longer than its bound is reported (supervisor_watch.py).

In-process runs (pendubot_lab.loop.closed_loop), 40 s each: a constant torque at the motor
that nothing knows of (the sim's hidden_torque) within +-1 V with either swing-up, and the
robustness benchmark's plant effects at their strongest; the README's example (+0.3 V)
balances with the default swing-up, in-process and on the lockstep graph.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest

from pendubot_controller.controller_node import PendubotController
from pendubot_controller.supervisor import PHASES, Supervisor, SupervisorSettings
from pendubot_controller.supervisor_watch import HELD_BALANCE, MISSES_REPORTED, SETTLE_ALLOWANCE
from pendubot_lab.loop.closed_loop import LoopConfig, Trajectory, simulate
from pendubot_lab.rig.launcher import GraphOptions
from pendubot_lab.studies.robustness import CRITERIA
from pendubot_lab.studies.thesis import THESIS_DISTURBANCE
from pendubot_model.model import HANGING
from pendubot_msgs_py.wire import encode_joint_states

from testkit.graph import GraphRun
from testkit.inprocess import fresh, rclpy_context

SETTLE, SWING_UP, BALANCE = (PHASES.index(p) for p in ('settle', 'swing_up', 'balance'))
DEFAULTS = SupervisorSettings()
BOUND = DEFAULTS.settle_time + SETTLE_ALLOWANCE  # a settle's, with the default settle_time
TORQUES = (0.3, -0.3, 0.6, -0.6, 1.0, -1.0)
#: Displaced and at rest: the first sample settles (a controller restarted mid-swing).
DISPLACED = (HANGING[0] + 0.6, 0.0, HANGING[1] - 0.3, 0.0)


@dataclass
class Watched:
    """A run and what its supervisor said before each sample k."""

    traj: Trajectory
    supervisor: Supervisor
    warnings: dict[int, str] = field(default_factory=dict)

    def runs(self) -> list[tuple[int, float, float]]:
        """(phase index, start [s], duration [s]) of each run of one phase."""
        phase, t = self.traj.phase, self.traj.t
        edges = np.r_[0, np.flatnonzero(np.diff(phase)) + 1, len(phase)]
        return [(int(phase[a]), float(t[a]), float(t[b - 1] - t[a]))
                for a, b in zip(edges[:-1], edges[1:], strict=True)]

    def warned(self, since: float, what: str) -> bool:
        dt = self.traj.t[1]
        return any(what in text for k, text in self.warnings.items() if k * dt >= since)


def watched(config: LoopConfig) -> Watched:
    seen: dict[str, object] = {}
    warnings: dict[int, str] = {}

    def on_sample(k: int, supervisor: Supervisor) -> None:
        seen['supervisor'] = supervisor
        text = supervisor.warning
        if text:
            warnings[k] = text
    traj = simulate(config, on_sample=on_sample)
    return Watched(traj, seen['supervisor'], warnings)


def assert_never_stuck(run: Watched, label: str, effects: bool = False) -> None:
    """Every swing-up ends within its timeout, every settle within its bound (or, with
    plant effects that keep the arm from resting, is reported past it and ends all the
    same), and a run that does not balance at its end is throwing again."""
    timeout = DEFAULTS.swing_up_timeout
    runs = run.runs()
    end = float(run.traj.t[-1])
    for i, (phase, start, seconds) in enumerate(runs):
        last = i == len(runs) - 1
        if phase == SWING_UP:
            assert seconds <= timeout + 0.01, f'{label}: a swing-up of {seconds:.2f} s'
        elif phase == SETTLE:
            if seconds > BOUND:
                assert effects, f'{label}: a settle of {seconds:.1f} s from {start:.1f} s'
                assert run.warned(start + BOUND, 'settle for'), f'{label}: not reported'
            assert last or runs[i + 1][0] == SWING_UP, f'{label}: a settle not thrown again'
    phase, start, seconds = runs[-1]
    if phase != BALANCE or seconds < HELD_BALANCE:
        thrown = max(s for p, s, _ in runs if p == SWING_UP)
        assert end - thrown < BOUND * (2 if effects else 1) + timeout, \
            f'{label}: not balanced, and no swing-up since {thrown:.1f} s'
        if run.supervisor.watch.misses >= MISSES_REPORTED:
            assert 'not balanced' in run.supervisor.warning, label


@pytest.mark.parametrize('method', ['pfl', 'energy'])
def test_every_constant_hidden_torque_is_settled_and_thrown_again(method: str) -> None:
    balanced = []
    for torque in TORQUES:
        settings = SupervisorSettings(swing_up_method=method,
                                      disturbance_voltage=THESIS_DISTURBANCE)
        run = watched(LoopConfig(duration=40.0, hidden_torque=torque, supervisor=settings))
        assert_never_stuck(run, f'{method} {torque:+} V')
        settles = [s for p, _, s in run.runs() if p == SETTLE]
        assert run.runs()[-1][0] == BALANCE or settles, f'{method} {torque:+} V never settled'
        balanced.append(run.runs()[-1][0] == BALANCE)
    print(f'\n{method}: balanced at 40 s with {sum(balanced)} of {len(TORQUES)} torques')


def test_the_readme_example_balances_with_the_thesis_swing_up() -> None:
    # scripts/run -- -p pendubot_sim:hidden_torque:=0.3: the thesis's throw is caught and
    # falls; the arm comes to rest 8.8 deg off hanging (a constant torque under a PD), which
    # the hanging test waited for in vain; now it is thrown again and held.
    run = watched(readme_example(40.0))
    phases = [p for p, _, _ in run.runs()]
    assert phases[:3] == [SWING_UP, BALANCE, SETTLE], 'the first catch falls'
    phase, start, seconds = run.runs()[-1]
    assert phase == BALANCE and start < 15.0, run.runs()
    late = run.traj.x[run.traj.t > 35.0]
    assert np.max(np.abs([math.remainder(q1 + q2 - math.pi / 2, math.tau)
                          for q1, q2 in late[:, [0, 2]]])) < math.radians(3.0)


def readme_example(duration: float) -> LoopConfig:
    return LoopConfig(duration=duration, hidden_torque=0.3, supervisor=SupervisorSettings(
        disturbance_voltage=THESIS_DISTURBANCE))


def test_a_swing_up_that_is_never_caught_keeps_being_thrown_and_says_so() -> None:
    # A catch window of a milliradian: no throw is ever caught, and the supervisor says so.
    run = watched(LoopConfig(duration=40.0, supervisor=SupervisorSettings(catch_window=1e-3)))
    assert_never_stuck(run, 'never caught')
    swing_ups = [s for p, s, _ in run.runs() if p == SWING_UP]
    assert len(swing_ups) >= 4, swing_ups
    text = run.supervisor.warning
    assert f'{len(swing_ups)} swing-ups in a row missed' in text
    assert 'not caught within 3 s' in text
    first = min(k for k, w in run.warnings.items() if 'not balanced' in w)
    assert first * run.traj.t[1] < swing_ups[MISSES_REPORTED] + 0.01  # from the third miss


@pytest.mark.parametrize('method', ['pfl', 'energy'])
def test_the_benchmarks_plant_effects_at_their_strongest_are_settled_and_thrown_again(
        method: str) -> None:
    for criterion in CRITERIA:
        strongest = criterion.levels[-1] if criterion.key != 'resolution' else \
            criterion.levels[0]
        config = LoopConfig(duration=40.0, x0=DISPLACED, supervisor=SupervisorSettings(
            swing_up_method=method)).with_changes(**{criterion.field: strongest},
                                                  effects_seed=1)
        run = watched(config)
        label = f'{method} {criterion.key}={strongest}'
        assert run.runs()[0][0] == SETTLE and len(run.runs()) > 1, f'{label}: never thrown'
        assert_never_stuck(run, label, effects=True)


@pytest.mark.graph
def test_the_readme_example_balances_on_the_lockstep_graph() -> None:
    opts = GraphOptions(clock='lockstep', mode='conditional', mu=0.25,
                        disturbance=THESIS_DISTURBANCE,
                        ros_args=['-p', 'pendubot_sim:hidden_torque:=0.3'])
    with GraphRun(opts) as run:
        run.run_for(14.2, timeout=120)
        t, x = run.trajectory()
        phases = [c['phase'] for c in run.controller]
    ref = readme_example(14.0)
    traj = simulate(ref)
    n = len(traj.t)
    np.testing.assert_array_equal(t[:n], traj.t)
    assert np.max(np.abs(x[:n] - traj.x)) <= 1e-9, 'the graph is not the in-process loop'
    changes = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert changes[:5] == ['swing_up', 'balance', 'settle', 'swing_up', 'balance'], changes
    assert phases[-1] == 'balance'


@pytest.mark.graph
def test_the_controller_reports_a_settle_past_its_bound_on_diagnostics() -> None:
    # Estimates of an arm that never rests: link 1 jerked by 0.2 rad every 0.1 s.
    with rclpy_context() as context, fresh(PendubotController, context, '/stuck') as node:
        dt_ns = 2_000_000
        bound_samples = int(round(BOUND / 0.002))
        for k in range(bound_samples + 500):
            x = (HANGING[0] + (0.1 if (k // 50) % 2 else -0.1), 0.0, HANGING[1], 0.0)
            node._on_estimate(encode_joint_states(k * dt_ns, x))
            if k == bound_samples - 500:
                node._publish_diagnostics()
                assert node.diagnostics.last.level == DiagnosticStatus.OK, 'within its bound'
        assert node.last_command.phase == 'settle'
        node._publish_diagnostics()
        status = node.diagnostics.last
    assert status.level == DiagnosticStatus.WARN
    assert status.message.startswith('settle: settle for 16 s (bound 15 s): waiting for both '
                                     'links to rest hanging'), status.message
