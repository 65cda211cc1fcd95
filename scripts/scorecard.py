#!/usr/bin/env python3
"""Score a balance law beside the thesis laws (see --help).

The same as the installed `scorecard` command; this wrapper keeps the command line of
`scripts/scorecard.py`.
"""

import sys

from pendubot_lab.tools.scorecard import main

if __name__ == '__main__':
    sys.exit(main())
