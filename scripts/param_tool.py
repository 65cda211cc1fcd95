#!/usr/bin/env python3
"""Read and set the running nodes' parameters (see --help).

The same as the installed `param_tool` command; this wrapper keeps the command line of
`scripts/param_tool.py`.
"""

import sys

from pendubot_lab.tools.param_tool import main

if __name__ == '__main__':
    sys.exit(main())
