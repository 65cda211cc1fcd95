#!/usr/bin/env python3
"""Write the instructor's key submissions for one student: a YAML per exercise naming the
key's law and, for its parameters, the student's true th1..th5 (what a perfect
identification finds), and the wrong ones (the same with the wrong law file).

    .venv/bin/python examples/course_key/make_key.py --student ada --output /tmp/key-ada

writes balance.yaml, integral.yaml, conditional.yaml and wrong_balance.yaml, ... into the
output folder. The course secret is --course-secret, else $PENDUBOT_COURSE_SECRET, else the
demo secret.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys

import yaml

from pendubot_controller.gains import CONDITIONAL_K
from pendubot_lab.course.student_rig import course_secret, student_rig
from pendubot_lab.studies.thesis import THESIS_DISTURBANCE
from pendubot_model.model import NOMINAL, upright_equilibrium

HERE = Path(__file__).resolve().parent
#: exercise -> (key law, wrong law, the law's other parameters)
LAWS = {
    'balance': ('balance_law.py:IdentifiedPolePlacement',
                'wrong_balance_law.py:ThesisTargetPolePlacement', {}),
    'integral': ('integral_law.py:IdentifiedIntegralAction',
                 'wrong_integral_law.py:WeakIntegralAction', {}),
    'conditional': ('conditional_law.py:OwnConditionalIntegrator',
                    'wrong_conditional_law.py:BuiltInConditional',
                    {'mu': 0.25, 'gamma': 1.0, 'k': 0.0, 'q1_weight': 0.03}),
}


def conditional_bound(th: dict[str, float], target_q1: float) -> dict[str, float]:
    """k and mu of the key's conditional integrator for part 2 (the student's rig, -1.6 V):
    k = 2 |u_e - d| [V], the holding voltage at the target on the identified model against
    the disturbance, twice over, at least the thesis's 3 V; mu grown alike (mu / k stays
    0.25 / 3: the same gain inside the boundary layer)."""
    u_e = float(upright_equilibrium(target_q1, NOMINAL.with_changes(**th)).voltage)
    k = max(CONDITIONAL_K, 2.0 * abs(u_e - THESIS_DISTURBANCE))
    return {'k': round(k, 4), 'mu': round(0.25 * k / CONDITIONAL_K, 4)}


def key_submissions(student: str, secret: str, output: Path) -> dict[str, Path]:
    """Write the key's and the wrong submissions of ``student`` into ``output``; name ->
    path ('balance', 'wrong_balance', ...)."""
    rig = student_rig(student, secret)
    params = rig.params()
    th = {f'th{i}': float(getattr(params, f'th{i}')) for i in range(1, 6)}
    output.mkdir(parents=True, exist_ok=True)
    written = {}
    for exercise, (key, wrong, extra) in LAWS.items():
        for name, law in ((exercise, key), (f'wrong_{exercise}', wrong)):
            path = output / f'{name}.yaml'
            file, _, cls = law.partition(':')
            own = conditional_bound(th, rig.target_q1) if exercise == 'conditional' else {}
            given = th | extra | own if name == exercise else {
                k: v for k, v in extra.items() if k in ('mu', 'gamma')}
            declared = {'law': f'{HERE / file}:{cls}', 'parameters': given}
            path.write_text(yaml.safe_dump(declared, sort_keys=False))
            written[name] = path
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--student', required=True)
    parser.add_argument('--output', type=Path, required=True)
    parser.add_argument('--course-secret', default=None)
    args = parser.parse_args(argv)
    try:
        secret = course_secret(args.course_secret, os.environ)
        for path in key_submissions(args.student, secret, args.output).values():
            print(path)
    except ValueError as err:
        print(f'make_key.py: {err}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
