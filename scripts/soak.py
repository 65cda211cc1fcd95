#!/usr/bin/env python3
"""Soak test: the rig in real time for minutes, with parameter changes (see --help).

The same as the installed `soak` command; this wrapper keeps the command line of
`scripts/soak.py`.
"""

import sys

from pendubot_lab.tools.soak import main

if __name__ == '__main__':
    sys.exit(main())
