#!/usr/bin/env python3
"""Record the Pendubot lab topics of a running graph to a ROS 2 MCAP file (plus a CSV).

Records encoders, joint_states, motor_voltage, true_state, controller_state and
/diagnostics with the recording QoS until --duration seconds of the sim's time have been
recorded (0: until Ctrl-C or SIGTERM), then closes the file properly and writes the CSV of
the time series next to it (one row per sample, see pendubot_msgs_py.recorder.COLUMNS).
A lockstep sim started with ``-p wait_for_true_state_subscribers:=1`` waits for it.

    scripts/record.py --output out/run.mcap --duration 60 --namespace rig2
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

import rclpy
from rclpy.signals import SignalHandlerOptions

from pendubot_msgs_py.node_tools import SignalStop
from pendubot_msgs_py.recorder import McapRecordWriter, Recorder, export_csv


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--output', type=Path, default=Path('out/recording.mcap'),
                        help='MCAP file to write (default out/recording.mcap)')
    parser.add_argument('--duration', type=float, default=0.0,
                        help="seconds of the sim's time to record (0 = until stopped)")
    parser.add_argument('--namespace', default='', help='namespace of the rig')
    parser.add_argument('--domain-id', type=int, default=None,
                        help="ROS_DOMAIN_ID (default: the environment's)")
    parser.add_argument('--no-csv', action='store_true', help='write no CSV export')
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    stop = SignalStop()
    rclpy.init(domain_id=args.domain_id, signal_handler_options=SignalHandlerOptions.NO)
    writer = McapRecordWriter(args.output, metadata={'namespace': args.namespace})
    recorder = Recorder(writer, namespace=args.namespace)
    print(f'recording to {args.output}', flush=True)
    last_print = 0.0
    try:
        while stop.why is None:
            rclpy.spin_once(recorder, timeout_sec=0.05)
            if args.duration > 0 and recorder.sim_time() >= args.duration:
                stop.request('duration reached')
            if time.monotonic() - last_print > 2.0:
                last_print = time.monotonic()
                print(f't={recorder.sim_time():8.2f} s  messages={writer.message_count}',
                      flush=True)
    finally:
        recorder.destroy_node()
        writer.close()
        rclpy.try_shutdown()
    print(f'stopped ({stop.why}): {writer.message_count} messages in {args.output}',
          flush=True)
    if not args.no_csv:
        csv_path = args.output.with_suffix('.csv')
        rows = export_csv(args.output, csv_path, args.namespace)
        print(f'{rows} samples in {csv_path}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
