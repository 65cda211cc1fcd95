#!/usr/bin/env python3
"""Start the lab's three nodes (see --help); `scripts/run` starts the lab with its defaults.

The same as the installed `start_graph` command; this wrapper keeps the command line of
`scripts/start_graph.py`.
"""

import sys

from pendubot_lab.tools.start_graph import main

if __name__ == '__main__':
    sys.exit(main())
