#!/usr/bin/env python3
"""The thesis experiment: runs, figures and metrics (see --help).

The same as the installed `experiment` command; this wrapper keeps the command line of
`scripts/experiment.py`.
"""

import sys

from pendubot_lab.tools.experiment import main

if __name__ == '__main__':
    sys.exit(main())
