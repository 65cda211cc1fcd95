"""The example balance law of a package of its own (examples/pendubot_example_laws), as a
user checks it: registered by name, balancing against the thesis's disturbance in-process
and on the graph, switched live without a bump, its parameters on the controller node."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pendubot_controller.controller_node import PendubotController
from pendubot_controller.law_registry import load_object, registered_names
from pendubot_controller.laws import MODES
from pendubot_controller.supervisor import PHASES, Supervisor, SupervisorSettings
from pendubot_example_laws.lqr_integral import LqrIntegralLaw
from pendubot_lab.loop.closed_loop import LoopConfig, Trajectory, simulate
from pendubot_lab.rig.launcher import GraphOptions
from pendubot_lab.tools import scorecard as scorecard_tool
from pendubot_model.run_defaults import SAMPLE_RATE_HZ, sample_period_ns
from pendubot_msgs_py.names import CONTROLLER_NODE

from testkit.graph import GraphRun, upright_error
from testkit.inprocess import fresh, rclpy_context

LAW = 'lqr_integral'
THESIS_Q1 = math.radians(75.0)
DT_NS = sample_period_ns(SAMPLE_RATE_HZ)
BALANCE = PHASES.index('balance')
DEFAULTS = {p.name: p.default for p in LqrIntegralLaw.parameters}


def in_process(duration: float, changes: dict[int, dict] | None = None,
               before: dict[int, Supervisor] | None = None) -> Trajectory:
    """The thesis experiment's loop with the example law; changes: sample k -> settings
    given to `Supervisor.configure` before sample k (as a parameter set between samples);
    before: filled with a copy of the supervisor as it was before each change."""
    def on_sample(k: int, supervisor: Supervisor) -> None:
        if changes and k in changes:
            if before is not None:
                before[k] = copy.deepcopy(supervisor)
            supervisor.configure(**changes[k])
    return simulate(LoopConfig(duration=duration, supervisor=SupervisorSettings(
        integrator_mode=LAW, disturbance_voltage=-1.6)), on_sample=on_sample)


def lockstep() -> GraphOptions:
    return GraphOptions(clock='lockstep', mode=LAW, disturbance=-1.6)


def per_sample(run: GraphRun) -> tuple[int, dict[str, np.ndarray]]:
    """(k0, the controller's records by sample k from the first true_state sample:
    voltage (N,) [V], mode (N,), phase (N,), z (N,)), complete from sample k0 on (before
    the catch; the samples before k0 are nan or '').

    The probe's controller_state subscription may miss a few of the first messages: it
    sees the publisher a little before the publisher sees it.
    """
    first_ns = run.states[0][0]
    records = run.controller
    ks = [(c['stamp_ns'] - first_ns) // DT_NS for c in records]
    k0 = ks[0]
    assert ks == list(range(k0, k0 + len(ks))), 'controller_state lost samples'
    assert k0 * DT_NS * 1e-9 < 0.5, f'controller_state recorded from sample {k0} only'
    missing = [math.nan] * k0
    return k0, {'voltage': np.array(missing + [c['voltage'] for c in records]),
                'mode': np.array([''] * k0 + [c['mode'] for c in records]),
                'phase': np.array([''] * k0 + [c['phase'] for c in records]),
                'z': np.array(missing + [c['states'].get('z', math.nan) for c in records])}


# ------------------------------------------------------------------------- the registry
def test_it_is_registered_by_name_beside_the_built_in_laws() -> None:
    names = registered_names()
    assert LAW in names and {'none', 'integral', 'conditional'} <= set(names)
    assert LAW in MODES
    assert load_object(LAW) is LqrIntegralLaw


# -------------------------------------------------------------------------- in-process
def test_in_process_it_catches_balances_and_removes_the_disturbances_offset() -> None:
    traj = in_process(10.0)
    balance = traj.phase == BALANCE
    assert traj.catch_time() is not None and traj.catch_time() < 1.0  # the lab's swing-up
    assert np.all(balance[traj.t >= traj.catch_time()]), 'it dropped the arm'
    late = traj.x[traj.t > 8.0]
    assert max(upright_error(s) for s in late) < math.radians(2.0)
    # the integral removes the -1.6 V's offset: q1 within the encoder's limit cycle of 75 deg
    assert abs(np.mean(late[:, 0]) - THESIS_Q1) < math.radians(0.25)
    assert np.max(np.abs(late[:, 0] - THESIS_Q1)) < math.radians(2.0)
    z = traj.law_state['z']
    assert np.all(np.isnan(z[~balance])) and np.all(np.isfinite(z[balance]))
    # z holds the 1.6 V: -K_z z = 1.6 V, K_z = -sqrt(q_integral / r) = -10 V/(rad s)
    assert 10.0 * z[-1] == pytest.approx(1.6, rel=0.1)


def test_in_process_a_switch_from_and_to_conditional_keeps_the_voltage() -> None:
    # At these samples the arm balances; the switch alone moves the voltage by less than
    # 0.1 V, the new law's output compared with the old one's at the same estimate.
    changes = {2000: {'integrator_mode': 'conditional'}, 3500: {'integrator_mode': LAW}}
    before: dict[int, Supervisor] = {}
    traj = in_process(9.0, changes, before)
    for k, supervisor in before.items():
        assert traj.phase[k - 1] == BALANCE and traj.phase[k] == BALANCE
        unswitched = supervisor.step(traj.t[k], traj.xhat[k])[0]
        assert abs(traj.voltage[k] - unswitched) < 0.1
    assert np.all(traj.phase[traj.t > 1.0] == BALANCE)
    assert abs(np.mean(traj.x[traj.t > 8.0, 0]) - THESIS_Q1) < math.radians(0.5)


# ------------------------------------------------------------------------------ graph
@pytest.mark.graph
def test_on_the_lockstep_graph_it_balances_and_equals_the_in_process_run() -> None:
    with GraphRun(lockstep()) as run:
        run.run_for(4.2, timeout=90)  # the controller records of 4 s have come too
        t, x = run.trajectory()
        k0, records = per_sample(run)
    ref = in_process(4.0)
    n = len(ref.t)
    assert len(t) >= n
    np.testing.assert_array_equal(t[:n], ref.t)
    assert np.max(np.abs(x[:n] - ref.x)) <= 1e-9
    assert records['phase'][n - 1] == 'balance' and np.all(records['mode'][k0:] == LAW)
    np.testing.assert_array_equal(records['voltage'][k0:n], ref.voltage[k0:n])
    np.testing.assert_array_equal(records['z'][k0:n], ref.law_state['z'][k0:n])
    assert max(upright_error(s) for s in x[t > 3.0]) < math.radians(3.0)


@pytest.mark.graph
def test_a_live_switch_to_conditional_and_back_is_bumpless_on_the_graph() -> None:
    with GraphRun(lockstep()) as run:
        run.run_for(2.0, timeout=60)
        assert run.phase() == 'balance'
        for mode, seconds in (('conditional', 2.5), (LAW, 3.5)):
            result = run.set_parameters(CONTROLLER_NODE, integrator_mode=mode)[0]
            assert result.successful, result.reason
            run.run_for(run.sim_time() + seconds, timeout=90)
        t, x = run.trajectory()
        k0, records = per_sample(run)
    mode, voltage = records['mode'], records['voltage']
    switches = [k for k in range(k0 + 1, len(mode)) if mode[k] != mode[k - 1]]
    assert [mode[k] for k in [k0, *switches]] == [LAW, 'conditional', LAW]
    assert np.all(records['phase'][np.flatnonzero(records['phase'] == 'balance')[0]:]
                  == 'balance'), 'a switch dropped the arm'
    for k in switches:  # motor_voltage does not jump at the switch
        assert abs(voltage[k] - voltage[k - 1]) < 0.8, (k, voltage[k - 2:k + 2])
    # The graph is the in-process loop switched at the same samples, where the switch
    # alone moves the voltage by less than 0.5 V (the same estimate, old law and new).
    before: dict[int, Supervisor] = {}
    ref = in_process((switches[-1] + 200) * DT_NS * 1e-9,
                     {k: {'integrator_mode': str(mode[k])} for k in switches}, before)
    n = len(ref.t)
    assert np.max(np.abs(x[:n] - ref.x)) <= 1e-9
    np.testing.assert_array_equal(voltage[k0:n], ref.voltage[k0:])
    for k, supervisor in before.items():
        assert abs(ref.voltage[k] - supervisor.step(ref.t[k], ref.xhat[k])[0]) < 0.5
    late = x[t > t[-1] - 1.0]
    assert abs(np.mean(late[:, 0]) - THESIS_Q1) < math.radians(1.0)


REFUSED = [('law.r', 0.0, 'range'), ('law.q_angle', -1.0, 'range'),
           ('law.q_integral', 1e9, 'range'), ('law.r', 'big', '')]


@pytest.mark.graph
def test_its_law_parameters_are_ros_parameters_changed_live_and_checked() -> None:
    names = [f'law.{name}' for name in DEFAULTS]
    with GraphRun(lockstep()) as run:
        run.run_for(2.5, timeout=60)
        assert run.get_parameters(CONTROLLER_NODE, *names) == {
            f'law.{name}': value for name, value in DEFAULTS.items()}
        for name, value, reason in REFUSED:
            result = run.set_parameters(CONTROLLER_NODE, **{name: value})[0]
            assert not result.successful, f'accepted {name} = {value!r}'
            assert result.reason and reason in result.reason.lower(), result.reason
            assert run.get_parameters(CONTROLLER_NODE, name) == {name: DEFAULTS[name[4:]]}
        result = run.set_parameters(CONTROLLER_NODE, **{'law.r': 4.0})[0]
        assert result.successful, result.reason
        assert run.get_parameters(CONTROLLER_NODE, 'law.r') == {'law.r': 4.0}
        run.run_for(run.sim_time() + 2.5, timeout=60)
        t, x = run.trajectory()
        k0, records = per_sample(run)
    voltage = records['voltage']
    # The change took effect at the sample where the graph leaves the unchanged loop, and
    # from there on the graph is the loop with r = 4 from that sample.
    n = min(len(voltage), len(t))
    unchanged = in_process(t[n - 1])
    k = k0 + int(np.flatnonzero(voltage[k0:n] != unchanged.voltage[k0:n])[0])
    assert k * DT_NS * 1e-9 > 2.5
    changed = in_process(unchanged.t[-1], {k: {'law_params': (('r', 4.0),)}})
    np.testing.assert_array_equal(voltage[k0:n], changed.voltage[k0:n])
    assert np.all(records['phase'][k:] == 'balance')
    assert abs(voltage[k] - voltage[k - 1]) < 0.8


@pytest.mark.graph
@pytest.mark.parametrize('mode, name, value', [(LAW, 'r', 2.0), ('conditional', 'gamma', 2.0)])
def test_a_law_parameter_given_at_start_up_is_the_laws_from_the_start(mode, name, value) -> None:
    with rclpy_context() as context, fresh(PendubotController, context, 'start_up', **{
            'integrator_mode': mode, f'law.{name}': value}) as node:
        assert node.ros_params[f'law.{name}'] == value
        assert node.supervisor.law.params[name] == value


@pytest.mark.slow
@pytest.mark.graph
def test_the_example_laws_scorecard_runs_beside_the_thesis_laws(tmp_path: Path) -> None:
    assert scorecard_tool.main(['--law', 'lqr_integral', '--runs', '2', '--duration', '12',
                                '--robustness-runs', '1', '--robustness-duration', '8',
                                '--criteria', 'delay', '--workers', '2',
                                '--output', str(tmp_path)]) == 0
    card = json.loads((tmp_path / 'scorecard.json').read_text())
    assert card['law']['name'] == 'lqr_integral'
    assert {'lqr_integral', 'integral', 'conditional_mu0.25'} <= set(card['laws'])
    law = card['laws']['lqr_integral']
    assert law['success']['median'] == 1.0  # caught and balanced in both runs
    assert 0.0 < card['robustness']['lqr_integral']['delay'] <= 1.0
    assert (tmp_path / 'scorecard.md').read_text().count('lqr_integral') >= 2
