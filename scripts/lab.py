#!/usr/bin/env python3
"""The lab course's tool (see --help and docs/course/README.md).

The same as the installed `lab` command; this wrapper keeps the command line of
`scripts/lab.py`.
"""

import sys

from pendubot_lab.tools.lab import main

if __name__ == '__main__':
    sys.exit(main())
