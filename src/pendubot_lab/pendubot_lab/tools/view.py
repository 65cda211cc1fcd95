"""``view``: serve a running rig to Foxglove over its WebSocket protocol (see --help).

The live view is `pendubot_lab.view.live_view.LiveView`; this is its command line. A bad option
value is refused before anything starts (one line, exit status 2). Started by a starter
(``scripts/start_graph.py --view``), it ends when the starter does.
"""

from __future__ import annotations

import argparse
import os
import sys

import rclpy
from rclpy.signals import SignalHandlerOptions

from pendubot_lab.cli.option_refusals import LabArgumentParser, check_port, check_range
from pendubot_lab.cli.shared_options import DefaultsHelpFormatter, add_rig_options
from pendubot_lab.view.live_view import DEFAULT_MAX_RATE, DEFAULT_PORT, VIEW_NICENESS, LiveView
from pendubot_lab.view.rig_parameters import rig_prefix
from pendubot_msgs_py.node_tools import (
    SignalStop,
    make_executor,
    spin_until_stopped,
    watch_parent,
)
from pendubot_msgs_py.view_feed import VIEW_FEED_RATE_HZ


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = LabArgumentParser(
        description='Serve a running Pendubot rig to Foxglove over its WebSocket protocol\n'
        '(Foxglove: Open connection > Foxglove WebSocket > ws://HOST:PORT).',
        formatter_class=DefaultsHelpFormatter)
    add_rig_options(parser)
    parser.add_argument('--port', type=int, default=DEFAULT_PORT,
                        help='WebSocket port (0: any free)')
    parser.add_argument('--host', default='127.0.0.1',
                        help='address to listen on (0.0.0.0: every interface)')
    parser.add_argument('--max-rate', type=float, default=DEFAULT_MAX_RATE,
                        help='[Hz] each watched topic is polled this often (wall clock) and its '
                        'newest sample sent (0: every message; true_state and joint_states '
                        f"come from the viewers' feeds up to {VIEW_FEED_RATE_HZ:g} Hz)")
    parser.add_argument('--nice', type=int, default=VIEW_NICENESS,
                        help='niceness added to the view, so that the loop comes first')
    args = parser.parse_args(argv)
    check_port(parser, '--port', args.port)
    check_range(parser, '--max-rate', args.max_rate, 0.0, unit='Hz')
    return args


def main(argv: list[str] | None = None) -> int:
    """Serve a running rig to Foxglove until Ctrl-C or SIGTERM."""
    args = parse_args(sys.argv[1:] if argv is None else argv)
    os.nice(args.nice)
    stop = SignalStop()
    watch = watch_parent(stop)  # started by a starter: ends with it
    rclpy.init(domain_id=args.domain_id, signal_handler_options=SignalHandlerOptions.NO)
    view = LiveView(args.namespace, args.port, args.host, args.max_rate)
    executor = make_executor()
    try:
        executor.add_node(view)
        view.start()
        print(f'serving the rig {rig_prefix(args.namespace) or "/"} to Foxglove on '
              f'ws://{args.host}:{view.port}', flush=True)
        spin_until_stopped(executor, stop)
    finally:
        if watch is not None:
            watch.end_if_gone()  # an orphan: nobody is left to shut down for
        view.stop()
        executor.shutdown()
        view.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
