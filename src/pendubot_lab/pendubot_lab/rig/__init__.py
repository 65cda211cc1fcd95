"""Starting and watching a rig: the node processes, their isolation and their parameters.

Holds the process starter (`launcher`, `die_with_parent`), the DDS isolation of a rig
(`isolation`, `dds_transport`), the parameter client of the nodes (`param_client`) and the
starter's status line (`status_monitor`).

May import: the interface (pendubot_msgs_py), the model and the three node packages; of
pendubot_lab, nothing.
"""
