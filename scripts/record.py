#!/usr/bin/env python3
"""Record a running rig into a rosbag2 bag directory (see --help).

The same as the installed `record` command; this wrapper keeps the command line of
`scripts/record.py`.
"""

import sys

from pendubot_lab.tools.record import main

if __name__ == '__main__':
    sys.exit(main())
