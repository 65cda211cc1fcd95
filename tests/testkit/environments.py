"""The environments the reproducibility tests run the lab in: every OpenBLAS kernel this CPU
can execute and numpy with its dispatched SIMD code paths disabled, chosen from the CPU's own
flags (``/proc/cpuinfo``), and those not run here with the reason."""

from __future__ import annotations

from pathlib import Path
import platform

from numpy._core import _multiarray_umath as multiarray

# OpenBLAS kernels by architecture: (OPENBLAS_CORETYPE, the CPU flags it needs). The
# flags are Linux's names in /proc/cpuinfo ('flags' on x86-64, 'Features' on ARM64).
BLAS_KERNELS = {
    'x86_64': (('Prescott', ()), ('Sandybridge', ('avx',)), ('Haswell', ('avx2', 'fma')),
               ('Zen', ('avx2', 'fma')), ('SkylakeX', ('avx512f',))),
    'aarch64': (('ARMV8', ()), ('NEOVERSEN1', ('asimd',)), ('NEOVERSEV1', ('sve',))),
}
KERNEL_ALIASES = {'AMD64': 'x86_64', 'arm64': 'aarch64'}


def cpu_flags(cpuinfo: str) -> set[str]:
    """The CPU feature flags in the text of /proc/cpuinfo (first processor's line)."""
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(':')
        if key.strip() in ('flags', 'Features'):
            return set(value.split())
    return set()


def blas_kernels(machine: str, flags: set[str]) -> tuple[list[str], list[str]]:
    """The OpenBLAS kernels this CPU can run, and those it cannot (with the missing flag)."""
    runnable, not_runnable = [], []
    for kernel, needs in BLAS_KERNELS.get(KERNEL_ALIASES.get(machine, machine), ()):
        missing = [f for f in needs if f not in flags]
        if missing:
            not_runnable.append(f'{kernel} (no {" ".join(missing)})')
        else:
            runnable.append(kernel)
    return runnable, not_runnable


def dispatched_on(names: tuple[str, ...] = ()) -> list[str]:
    """numpy's dispatched targets that this CPU runs, those containing one of names if any."""
    return [f for f in multiarray.__cpu_dispatch__
            if multiarray.__cpu_features__.get(f) and (not names or any(n in f for n in names))]


def environments() -> tuple[dict[str, dict[str, str]], dict[str, str]]:
    """The environments to run in (name -> variables) and those not run here (name -> why)."""
    flags = cpu_flags(Path('/proc/cpuinfo').read_text() if Path('/proc/cpuinfo').exists()
                      else '')
    kernels, not_runnable = blas_kernels(platform.machine(), flags)
    chosen: dict[str, dict[str, str]] = {'defaults': {}}
    chosen.update({f'OpenBLAS {k}': {'OPENBLAS_CORETYPE': k} for k in kernels})
    not_run = {f'OpenBLAS {k.split()[0]}': f'this CPU cannot run it: {k}' for k in not_runnable}
    for name, targets in (('numpy without AVX-512', dispatched_on(('AVX512', 'X86_V4'))),
                          ('numpy baseline SIMD only', dispatched_on())):
        if targets:
            chosen[name] = {'NPY_DISABLE_CPU_FEATURES': ' '.join(targets)}
        else:
            not_run[name] = 'this CPU runs none of the targets it would disable'
    return chosen, not_run


ENVIRONMENTS, NOT_RUN = environments()
