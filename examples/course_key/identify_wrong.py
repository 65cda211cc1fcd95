"""A typical wrong answer to the ``identify`` exercise: the key's fit (identify_fit.py)
with friction left out of the model, as if the joints had none.

    python examples/course_key/identify_wrong.py chirp.csv prbs.csv steps.csv -o wrong.yaml

The arm's friction is then reported as 0 (the friction criteria fail by 100 %), and the
losses it causes are blamed on the other parameters.
"""

from __future__ import annotations

from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent))

from identify_fit import main  # noqa: E402 - found next to this file

if __name__ == '__main__':
    sys.exit(main([*sys.argv[1:], '--no-friction']))
