#!/usr/bin/env python3
"""Serve a running Pendubot rig to Foxglove over its WebSocket protocol (the live view).

Channels for every rig topic (cdr, ros2msg schemas, the bytes as published), a 3D scene of
the arm (true state and estimate), the nodes' parameters as <node>.<parameter> (set through
each node's parameter service) and the rig's time. In Foxglove: Open connection >
Foxglove WebSocket > ws://127.0.0.1:8765, then import the layout docs/foxglove_layout.json.
``scripts/start_graph.py --view`` starts it with the graph.

    scripts/view.py --namespace rig2 --port 8766
"""

from __future__ import annotations

import sys

from pendubot_msgs_py.live_view import main

if __name__ == '__main__':
    sys.exit(main())
