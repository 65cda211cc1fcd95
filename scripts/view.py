#!/usr/bin/env python3
"""Serve a running rig to Foxglove (see --help).

The same as the installed `view` command; this wrapper keeps the command line of
`scripts/view.py`.
"""

import sys

from pendubot_lab.tools.view import main

if __name__ == '__main__':
    sys.exit(main())
