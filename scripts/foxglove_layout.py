#!/usr/bin/env python3
"""Write the Foxglove layout docs/foxglove_layout.json (see --help).

The same as the installed `foxglove_layout` command; this wrapper keeps the command line of
`scripts/foxglove_layout.py`.
"""

import sys

from pendubot_lab.tools.foxglove_layout import main

if __name__ == '__main__':
    sys.exit(main())
