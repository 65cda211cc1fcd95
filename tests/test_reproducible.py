"""The per-sample computation gives the same bits whatever BLAS kernel or SIMD features run.

The quantised closed loop turns a one-ulp difference into another trajectory, so the lab
run is repeated in fresh interpreters under every OpenBLAS kernel this CPU can execute and
with numpy's dispatched SIMD code paths disabled, and every run must give the same digest
of its arrays. The environments are chosen from the CPU's own flags (``/proc/cpuinfo``),
so no child is asked to run instructions the machine lacks; the ones chosen are printed.

Two guards keep the test from passing by the settings having no effect: a BLAS fingerprint
(a matrix product and long dot products, whose rounding depends on the kernel's blocking
and vector width) must take at least two values among the BLAS kernels, and a child whose
numpy was told to disable a dispatched target must report that target off and no warning
that it ignored the setting.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.loop.closed_loop import LoopConfig, simulate

from testkit.environments import (
    BLAS_KERNELS,
    ENVIRONMENTS,
    KERNEL_ALIASES,
    NOT_RUN,
    blas_kernels,
    cpu_flags,
)

pytestmark = pytest.mark.graph

RUN = """
import ctypes, glob, json, os, sys
import numpy as np
from numpy._core import _multiarray_umath as multiarray
from pendubot_lab.loop.closed_loop import LoopConfig, simulate
from pendubot_controller.supervisor import SupervisorSettings

def blas_core() -> str:
    libs = os.path.join(os.path.dirname(np.__file__), os.pardir, 'numpy.libs', '*openblas*')
    for path in glob.glob(libs):
        lib = ctypes.CDLL(path)
        for name in ('scipy_openblas_get_corename64_', 'scipy_openblas_get_corename',
                     'openblas_get_corename64_', 'openblas_get_corename'):
            if hasattr(lib, name):
                getattr(lib, name).restype = ctypes.c_char_p
                return getattr(lib, name)().decode()
    return 'unknown'

rng = np.random.default_rng(7)
a, b = rng.standard_normal((64, 64)), rng.standard_normal((64, 64))
fingerprint = float((a @ b).sum()) + sum(
    float(rng.standard_normal(257) @ rng.standard_normal(257)) for _ in range(200))
runs = {
    'conditional, thesis gains': LoopConfig(duration=20.0, supervisor=SupervisorSettings(
        integrator_mode='conditional', law_params=(('mu', 0.25),), disturbance_voltage=-1.6)),
    'integral, model gains': LoopConfig(duration=20.0, supervisor=SupervisorSettings(
        integrator_mode='integral', gain_source='model', disturbance_voltage=-1.6)),
}
print(json.dumps({
    'fingerprint': fingerprint.hex(), 'blas_core': blas_core(),
    'simd_on': [f for f in multiarray.__cpu_dispatch__ if multiarray.__cpu_features__.get(f)],
    'digests': {name: simulate(c).digest() for name, c in runs.items()}}))
"""



def run_in(env_changes: dict[str, str]) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ('OPENBLAS_CORETYPE', 'OPENBLAS_L2_SIZE', 'NPY_DISABLE_CPU_FEATURES')}
    env.update(env_changes)
    out = subprocess.run([sys.executable, '-W', 'always', '-c', RUN], env=env,
                         capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    result['stderr'] = out.stderr
    return result


@pytest.fixture(scope='module')
def results() -> dict[str, dict]:
    ran = {name: run_in(env) for name, env in ENVIRONMENTS.items()}
    for name, result in ran.items():
        print(f'ran: {name}: BLAS core {result["blas_core"]}, numpy SIMD on '
              f'{" ".join(result["simd_on"]) or "baseline only"}')
    return ran


@pytest.mark.unit
def test_the_cpu_flags_choose_the_kernels() -> None:
    avx2_machine = {'sse2', 'avx', 'avx2', 'fma'}
    assert blas_kernels('x86_64', avx2_machine) == (
        ['Prescott', 'Sandybridge', 'Haswell', 'Zen'], ['SkylakeX (no avx512f)'])
    assert blas_kernels('x86_64', avx2_machine | {'avx512f'})[0][-1] == 'SkylakeX'
    assert blas_kernels('aarch64', {'asimd'}) == (['ARMV8', 'NEOVERSEN1'],
                                                  ['NEOVERSEV1 (no sve)'])
    assert cpu_flags('processor\t: 0\nflags\t\t: fpu sse2 avx2\n') == {'fpu', 'sse2', 'avx2'}


@pytest.mark.slow
@pytest.mark.parametrize('environment', [*ENVIRONMENTS, *NOT_RUN])
def test_lab_run_is_bit_identical_under_every_blas_kernel_and_simd_setting(
        environment: str, results) -> None:
    """Environments this CPU cannot run are reported as skipped, with the reason."""
    if environment in NOT_RUN:
        pytest.skip(f'{environment}: {NOT_RUN[environment]}')
    assert results[environment]['digests'] == results['defaults']['digests']


@pytest.mark.slow
def test_at_least_three_environments_really_differ(results) -> None:
    if KERNEL_ALIASES.get(platform.machine(), platform.machine()) not in BLAS_KERNELS:
        pytest.skip(f'no OpenBLAS kernels listed for {platform.machine()}')
    blas = {r['fingerprint'] for n, r in results.items() if n.startswith('OpenBLAS ')}
    assert len(blas) >= 2, 'every OpenBLAS kernel computed the same fingerprint'
    signatures = {(r['fingerprint'], tuple(r['simd_on'])) for r in results.values()}
    assert len(signatures) >= 3, signatures


@pytest.mark.slow
def test_numpy_really_disabled_what_it_was_told_to(results) -> None:
    for name, env in ENVIRONMENTS.items():
        told = env.get('NPY_DISABLE_CPU_FEATURES', '').split()
        assert 'cannot disable' not in results[name]['stderr'], results[name]['stderr']
        assert not set(told) & set(results[name]['simd_on']), name


@pytest.mark.slow
def test_this_process_gives_the_same_bits(results) -> None:
    config = LoopConfig(duration=20.0, supervisor=SupervisorSettings(
        integrator_mode='conditional', law_params=(('mu', 0.25),), disturbance_voltage=-1.6))
    assert simulate(config).digest() == \
        results['defaults']['digests']['conditional, thesis gains']
