"""The law that runs a saved policy: the same bits as the environment it was trained in,
refused with its reason when its file is missing, corrupt or of the wrong sizes."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pendubot_controller.gains import design_gains
from pendubot_controller.law_api import build_law, law_parameters, make_context
from pendubot_controller.law_registry import LawSpecError
from pendubot_controller.policy_law import Policy, save_policy
from pendubot_controller.supervisor import PHASES, SupervisorSettings
from pendubot_lab.learning.env import PendubotLabEnv
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_lab.studies.experiment import law_case
from pendubot_lab.tools import experiment as experiment_tool
from pendubot_model.model import NOMINAL

pytestmark = pytest.mark.unit

SPEC = 'pendubot_controller.policy_law:PolicyLaw'


def linear_policy(path: Path) -> Path:
    """The linear law u = -K e + u_e as a policy file without hidden layers."""
    gains = design_gains()
    w = np.array([[*(-np.asarray(gains.K, dtype=float)), 0.0]])
    save_policy(path, [(w, np.array([gains.u_e]))], squash=False, action_scale=1.0,
                seed=0, command='by hand: the linear law')
    return path


def mlp_policy(path: Path, seed: int = 1, hold: int = 1) -> Path:
    """A random tanh MLP of two hidden layers of 16 (it does not balance), each output held
    for ``hold`` samples."""
    rng = np.random.default_rng(seed)
    layers = [(rng.normal(0, 0.3, (16, 5)), rng.normal(0, 0.1, 16)),
              (rng.normal(0, 0.3, (16, 16)), rng.normal(0, 0.1, 16)),
              (rng.normal(0, 0.1, (1, 16)), np.zeros(1))]
    save_policy(path, layers, input_scale=np.array([0.2, 2.0, 0.2, 2.0, 2.0]),
                hold_samples=hold)
    return path


def policy_settings(path: Path, **changes: object) -> SupervisorSettings:
    return replace(SupervisorSettings(integrator_mode=SPEC,
                                      law_params=(('policy_file', str(path)),)), **changes)


def test_a_linear_policy_file_balances_as_the_linear_law_under_the_disturbance(
        tmp_path: Path) -> None:
    path = linear_policy(tmp_path / 'linear.npz')
    run = simulate(LoopConfig(duration=8.0, supervisor=policy_settings(
        path, disturbance_voltage=-1.6)))
    assert run.catch_time() is not None
    balance = run.phase == PHASES.index('balance')
    assert balance[run.t > 1.0].all()
    assert abs(np.median(run.x[run.t > 7.0, 0]) - 1.309 - 0.72) < 0.05  # the linear offset


@pytest.mark.parametrize('make, hold', [(linear_policy, 1), (mlp_policy, 1), (mlp_policy, 5)])
def test_the_law_gives_the_bits_of_the_environment_fed_the_same_policy(
        tmp_path: Path, make, hold: int) -> None:
    """A policy file run as the law acts as in the environment whose frame_skip is the
    file's hold_samples: the same estimates, the same voltages."""
    path = make(tmp_path / 'policy.npz') if hold == 1 else make(tmp_path / 'p.npz', hold=hold)
    policy = Policy(path)
    assert policy.hold_samples == hold
    env = PendubotLabEnv(task='balance', disturbance=-1.6, duration=0.6, frame_skip=hold)
    obs, _ = env.reset(seed=5)
    k0, observations, actions = env.run.k, [obs], []
    terminated = truncated = False
    while not (terminated or truncated):
        u = policy.output(tuple(float(v) for v in obs[4:9]))
        actions.append(u)
        obs, _, terminated, truncated, _ = env.step(np.array([u]))
        observations.append(obs)
    n = env.run.k - k0  # samples the episode ran
    config = replace(env.run.config, supervisor=policy_settings(path,
                                                                disturbance_voltage=-1.6),
                     duration=(k0 + n) * env.run.dt)
    lab = simulate(config)
    # An observation at each action's first sample, and the last one where the episode ended.
    seen = [k0 + i * hold for i in range(len(actions))] + [k0 + n]
    assert np.array_equal(lab.xhat[seen], np.array(observations)[:, :4])
    voltages = np.repeat(actions, hold)[:n]
    applied = n - 1 if terminated else n  # the sample of a fall gets the settle voltage
    assert np.array_equal(lab.u_law[k0:k0 + applied], voltages[:applied])
    assert terminated == (make is mlp_policy)


def test_the_first_sample_of_the_law_holds_and_a_switch_into_it_is_bumpless(
        tmp_path: Path) -> None:
    gains = design_gains()
    context = make_context(gains, NOMINAL, 0.002)
    law = build_law(SPEC, context, {'policy_file': str(mlp_policy(tmp_path / 'p.npz'))})
    e = (0.01, 0.0, -0.01, 0.0)
    assert law.step(e, 0.002) == context.u_e
    assert law.step(e, 0.002) != context.u_e
    law.match_output(1.234, e)
    assert law.step(e, 0.002) == 1.234


def bad_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    corrupt = tmp_path / 'corrupt.npz'
    corrupt.write_bytes(b'PK\x03\x04 not a zip at all')
    wide = tmp_path / 'wide.npz'
    save_policy(wide, [(np.zeros((1, 5)), np.zeros(1))])
    with np.load(wide) as data:
        arrays = dict(data)
    np.savez(tmp_path / 'in9.npz', **{**arrays, 'weights_0': np.zeros((1, 9))})
    np.savez(tmp_path / 'out2.npz', **{**arrays, 'weights_0': np.zeros((2, 5)),
                                      'biases_0': np.zeros(2)})
    np.savez(tmp_path / 'nan.npz', **{**arrays, 'weights_0': np.full((1, 5), np.nan)})
    np.savez(tmp_path / 'format.npz', **{**arrays, 'format': np.array('onnx')})
    np.savez(tmp_path / 'hold.npz', **{**arrays, 'hold_samples': np.array(0)})
    return {'missing': (tmp_path / 'nothing.npz', 'does not exist'),
            'empty': ('', 'no policy file: set law.policy_file'),
            'corrupt': (corrupt, 'not a policy file'),
            'input size': (tmp_path / 'in9.npz', 'must take 5'),
            'output size': (tmp_path / 'out2.npz', 'one output'),
            'nan': (tmp_path / 'nan.npz', 'finite numbers'),
            'format': (tmp_path / 'format.npz', 'expected .pendubot-mlp-1'),
            'hold': (tmp_path / 'hold.npz', 'hold_samples must be one integer in 1..100')}


@pytest.mark.parametrize('case', ['missing', 'empty', 'corrupt', 'input size', 'output size',
                                  'nan', 'format', 'hold'])
def test_a_bad_policy_file_is_refused_with_its_reason(tmp_path: Path, case: str) -> None:
    path, reason = bad_files(tmp_path)[case]
    context = make_context(design_gains(), NOMINAL, 0.002)
    with pytest.raises(LawSpecError, match=reason):
        build_law(SPEC, context, {'policy_file': str(path)})


def test_the_file_keeps_its_seed_and_command(tmp_path: Path) -> None:
    policy = Policy(linear_policy(tmp_path / 'linear.npz'))
    assert policy.metadata == {'seed': 0, 'command': 'by hand: the linear law'}


def test_a_policy_law_of_ones_own_names_its_file_and_runs_by_spec(tmp_path: Path) -> None:
    """A file with a PolicyLaw subclass that names its policy file is a law without
    parameters, run by its spec as any law (the tools that take a law by name take it)."""
    linear_policy(tmp_path / 'my_policy.npz')
    law_file = tmp_path / 'my_law.py'
    law_file.write_text(
        'from pathlib import Path\n'
        'from pendubot_controller.policy_law import PolicyLaw\n\n\n'
        'class MyPolicy(PolicyLaw):\n'
        "    file = Path(__file__).with_name('my_policy.npz')\n"
        '    parameters = ()\n')
    spec = f'{law_file}:MyPolicy'
    assert law_parameters(spec) == ()
    mine = simulate(LoopConfig(duration=3.0, supervisor=SupervisorSettings(
        integrator_mode=spec, disturbance_voltage=-1.6)))
    by_parameter = simulate(LoopConfig(duration=3.0, supervisor=policy_settings(
        tmp_path / 'my_policy.npz', disturbance_voltage=-1.6)))
    assert np.array_equal(mine.x, by_parameter.x)
    (tmp_path / 'my_policy.npz').unlink()
    with pytest.raises(LawSpecError, match='does not exist'):
        build_law(spec, make_context(design_gains(), NOMINAL, 0.002), {})


def test_the_experiment_takes_the_law_policy_with_its_file_from_controller_settings(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``experiment.py --law policy --controller law.policy_file=FILE``: the file reaches
    the law from the start (a missing one is refused before anything runs)."""
    path = linear_policy(tmp_path / 'linear.npz')
    args = experiment_tool.parse_args(['--law', 'policy', '--controller',
                                       f'law.policy_file={path}', '--output',
                                       str(tmp_path / 'out')])
    case = law_case(args.law)
    case = replace(case, overrides=args.overrides)
    assert dict(case.settings().law_params) == {'policy_file': str(path)}
    assert simulate(case.loop_config(3.0)).catch_time() is not None
    with pytest.raises(SystemExit) as refused:
        experiment_tool.parse_args(['--law', 'policy', '--controller',
                                    f'law.policy_file={tmp_path / "missing.npz"}'])
    assert refused.value.code == 2
    assert 'does not exist' in capsys.readouterr().err
