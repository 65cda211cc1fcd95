#!/usr/bin/env python3
"""Benchmarks of the lab, one subcommand per section (see --help).

The same as the installed `bench` command; this wrapper keeps the command line of
`scripts/bench.py`.
"""

import sys

from pendubot_lab.bench.cli import main

if __name__ == '__main__':
    sys.exit(main())
