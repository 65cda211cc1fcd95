#!/usr/bin/env python3
"""Robustness benchmark of the balance laws (see --help).

The same as the installed `robustness` command; this wrapper keeps the command line of
`scripts/robustness.py`.
"""

import sys

from pendubot_lab.tools.robustness import main

if __name__ == '__main__':
    sys.exit(main())
