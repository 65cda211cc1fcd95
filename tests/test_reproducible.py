"""The per-sample computation gives the same bits whatever BLAS kernel or SIMD features run.

The quantised closed loop turns a one-ulp difference into another trajectory, so the lab
run is repeated in fresh interpreters under OpenBLAS's Prescott, Haswell and SkylakeX
kernels and with numpy's AVX-512 (and all dispatched SIMD) code paths disabled, and every
run must give the same digest of its arrays. A BLAS fingerprint (a sum of small dot
products) shows that the environments really change what BLAS computes.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

from numpy._core import _multiarray_umath as multiarray
import pytest

from pendubot_controller.supervisor import SupervisorSettings
from pendubot_lab.closed_loop import LoopConfig, simulate

RUN = """
import json
import numpy as np
from pendubot_lab.closed_loop import LoopConfig, simulate
from pendubot_controller.supervisor import SupervisorSettings
rng = np.random.default_rng(7)
fingerprint = sum(float(rng.standard_normal(4) @ rng.standard_normal(4)) for _ in range(2000))
runs = {
    'conditional, thesis gains': LoopConfig(duration=20.0, supervisor=SupervisorSettings(
        integrator_mode='conditional', mu=0.25, disturbance_voltage=-1.6)),
    'integral, model gains': LoopConfig(duration=20.0, supervisor=SupervisorSettings(
        integrator_mode='integral', gain_source='model', disturbance_voltage=-1.6)),
}
print(json.dumps({'fingerprint': fingerprint.hex(),
                  'digests': {name: simulate(c).digest() for name, c in runs.items()}}))
"""


def simd_features(names: tuple[str, ...]) -> str:
    """The names of numpy's dispatched CPU features this machine has that match."""
    return ' '.join(f for f in multiarray.__cpu_dispatch__
                    if multiarray.__cpu_features__.get(f) and any(n in f for n in names))


ENVIRONMENTS = {
    'OpenBLAS Prescott': {'OPENBLAS_CORETYPE': 'Prescott'},
    'OpenBLAS Haswell': {'OPENBLAS_CORETYPE': 'Haswell'},
    'OpenBLAS SkylakeX': {'OPENBLAS_CORETYPE': 'SkylakeX'},
    'numpy without AVX-512': {'NPY_DISABLE_CPU_FEATURES': simd_features(('AVX512', 'X86_V4'))},
    'numpy baseline SIMD only': {'NPY_DISABLE_CPU_FEATURES': simd_features(
        ('AVX512', 'X86_V', 'AVX', 'FMA', 'ASIMD', 'SVE', 'NEON'))},
}


def run_in(env_changes: dict[str, str]) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ('OPENBLAS_CORETYPE', 'OPENBLAS_L2_SIZE', 'NPY_DISABLE_CPU_FEATURES')}
    env.update({k: v for k, v in env_changes.items() if v})
    out = subprocess.run([sys.executable, '-c', RUN], env=env, capture_output=True, text=True,
                         timeout=600, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope='module')
def results() -> dict[str, dict]:
    return {name: run_in(env) for name, env in ENVIRONMENTS.items()}


def test_lab_run_is_bit_identical_under_every_blas_kernel_and_simd_setting(results) -> None:
    reference = results['OpenBLAS Prescott']['digests']
    for name, result in results.items():
        assert result['digests'] == reference, name


def test_the_environments_really_change_blas(results) -> None:
    if platform.machine() not in ('x86_64', 'AMD64'):
        pytest.skip('OPENBLAS_CORETYPE names x86-64 kernels')
    fingerprints = {r['fingerprint'] for r in results.values()}
    assert len(fingerprints) > 1, 'every environment ran the same BLAS kernel'


def test_this_process_gives_the_same_bits(results) -> None:
    config = LoopConfig(duration=20.0, supervisor=SupervisorSettings(
        integrator_mode='conditional', mu=0.25, disturbance_voltage=-1.6))
    assert simulate(config).digest() == \
        results['OpenBLAS Prescott']['digests']['conditional, thesis gains']
