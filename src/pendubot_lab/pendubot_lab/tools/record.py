"""Record the Pendubot lab topics of a running graph as a rosbag2 bag (plus a CSV).

Records encoders, joint_states, motor_voltage, true_state, controller_state and
/diagnostics with the recording QoS until --duration seconds of the sim's time have been
recorded (0: until Ctrl-C or SIGTERM), then closes the recording properly and writes the
CSV of the time series beside it (one row per sample, see pendubot_lab.recording.recorder.COLUMNS).
The recording is a bag directory as ``ros2 bag record -s mcap`` writes it (metadata.yaml and
one .mcap; ``ros2 bag info/play`` and Foxglove open it); an --output ending in .mcap writes
that one MCAP file instead. With --sim-time (a lockstep rig) the log times are the rig's
simulated time, so a replay runs at the recorded pace. A lockstep sim never runs far ahead
of a recorder (the recording is complete however slow the recorder), and one started with
``-p wait_for_recorders:=1`` (``start_graph --record DIR`` does it all) waits for it before
step 0. In real time a message the recorder loses is counted per topic: in the summary
line, its /diagnostics (WARN) and the recording's metadata (``lost_messages.<topic>``). A
bad option value or an output that cannot be written is refused before anything starts
(one line, exit status 2). The recorder's DDS traffic goes over UDP, not shared memory, so
a recorder that stalls takes up again as soon as it runs (pendubot_lab.rig.dds_transport).

    scripts/record.py --output out/run --duration 60 --namespace rig2 --sim-time
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

import rclpy
from rclpy.signals import SignalHandlerOptions

from pendubot_lab.cli.option_refusals import (
    LabArgumentParser,
    check_range,
    check_recording_output,
)
from pendubot_lab.cli.shared_options import add_rig_options
from pendubot_lab.recording.bag import csv_path_for
from pendubot_lab.recording.bag_writer import open_writer
from pendubot_lab.recording.reading import export_csv
from pendubot_lab.recording.recorder import RECORDED_TOPICS, Recorder
from pendubot_lab.rig.dds_transport import use_udp_transport
from pendubot_msgs_py.names import CONTROLLER_STATE_TOPIC
from pendubot_msgs_py.node_tools import (
    SignalStop,
    freeze_heap,
    make_executor,
    spin_slice,
    watch_parent,
)

#: [s] the recorder goes on taking messages this long after it was asked to stop.
DRAIN_TIME = 0.3
#: [s] a recorder started by a starter that is gone closes its recording and writes its CSV
#: within this, else it ends anyway (`watch_parent`).
ORPHAN_GRACE = 10.0


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = LabArgumentParser(description=__doc__,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--output', type=Path, default=Path('out/recording'),
                        help='bag directory to write, or a file name ending in .mcap '
                        '(default out/recording)')
    parser.add_argument('--sim-time', action='store_true',
                        help="log times on the rig's /clock (lockstep; default: wall clock)")
    parser.add_argument('--duration', type=float, default=0.0,
                        help="seconds of the sim's time to record (0 = until stopped)")
    add_rig_options(parser)
    parser.add_argument('--no-csv', action='store_true', help='write no CSV export')
    parser.add_argument('--no-controller-state', action='store_true',
                        help="record no controller_state, for a controller of one's own that "
                        'publishes none (not waited for; with --sim-time the CSV voltage '
                        'comes from motor_voltage)')
    args = parser.parse_args(argv)
    check_recording_output(parser, '--output', args.output)
    check_range(parser, '--duration', args.duration, 0.0, unit='s')
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    stop = SignalStop()
    watch = watch_parent(stop, ORPHAN_GRACE)  # started by a starter: stops when it is gone
    use_udp_transport()  # a recorder that stalls takes up again (module docstring)
    rclpy.init(domain_id=args.domain_id, signal_handler_options=SignalHandlerOptions.NO)
    writer = open_writer(args.output, metadata={'namespace': args.namespace})
    topics = tuple(tm for tm in RECORDED_TOPICS
                   if not (args.no_controller_state and tm[0] == CONTROLLER_STATE_TOPIC))
    recorder = Recorder(writer, namespace=args.namespace, sim_time=args.sim_time, topics=topics)
    executor = make_executor()
    executor.add_node(recorder)
    freeze_heap()
    print(f'recording to {args.output}', flush=True)
    last_print = 0.0
    try:
        while stop.why is None:
            spin_slice(executor, 0.05)
            if args.duration > 0 and recorder.sim_time() >= args.duration:
                stop.request('duration reached')
            if time.monotonic() - last_print > 2.0:
                last_print = time.monotonic()
                print(f't={recorder.sim_time():8.2f} s  messages={writer.message_count}',
                      flush=True)
        drain_until = time.monotonic() + DRAIN_TIME
        while time.monotonic() < drain_until:  # what the rig sent with the last samples
            spin_slice(executor, 0.05)
    finally:
        if watch is not None:
            watch.before_shutdown()
        executor.shutdown()
        recorder.destroy_node()
        writer.close()
        rclpy.try_shutdown()
    lost = ', '.join(f'{t} {n}' for t, n in recorder.lost.items())
    print(f'stopped ({stop.why}): {writer.message_count} messages in {args.output}; '
          f'lost: {lost}', flush=True)
    if not args.no_csv:
        csv_path = csv_path_for(args.output)
        rows = export_csv(args.output, csv_path, args.namespace,
                          commands=args.no_controller_state and args.sim_time)
        print(f'{rows} samples in {csv_path}', flush=True)
    if watch is not None:
        watch.end_if_gone()
    return 0


if __name__ == '__main__':
    sys.exit(main())
