"""Recordings of a rig: the recorder node, the MCAP/rosbag2 bag it writes and reading it back.

Holds the bag format (`bag`), its writer (`bag_writer`), the recorder (`recorder`) and the
reader that turns a recording into one row per sample and CSV (`reading`).

May import: the interface (pendubot_msgs_py) and the model; of pendubot_lab, nothing.
"""
