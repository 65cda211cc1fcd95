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

from pendubot_lab.course.student_rig import course_secret, student_rig

HERE = Path(__file__).resolve().parent
#: exercise -> (key law, wrong law, the law's other parameters)
LAWS = {
    'balance': ('balance_law.py:IdentifiedPolePlacement',
                'wrong_balance_law.py:ThesisTargetPolePlacement', {}),
    'integral': ('integral_law.py:IdentifiedIntegralAction',
                 'wrong_integral_law.py:WeakIntegralAction', {}),
    'conditional': ('conditional_law.py:OwnConditionalIntegrator',
                    'wrong_conditional_law.py:BuiltInConditional',
                    {'mu': 0.25, 'gamma': 1.0, 'q1_weight': 0.03}),
}


def key_submissions(student: str, secret: str, output: Path) -> dict[str, Path]:
    """Write the key's and the wrong submissions of ``student`` into ``output``; name ->
    path ('balance', 'wrong_balance', ...)."""
    params = student_rig(student, secret).params()
    th = {f'th{i}': float(getattr(params, f'th{i}')) for i in range(1, 6)}
    output.mkdir(parents=True, exist_ok=True)
    written = {}
    for exercise, (key, wrong, extra) in LAWS.items():
        for name, law in ((exercise, key), (f'wrong_{exercise}', wrong)):
            path = output / f'{name}.yaml'
            file, _, cls = law.partition(':')
            given = th | extra if name == exercise else {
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
