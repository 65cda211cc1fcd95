"""Starting and watching a rig: the node processes, their isolation and their parameters.

Holds the process starter (`launcher`, `die_with_parent`), the DDS isolation of a rig
(`isolation`, `dds_transport`) and the clean-up of a killed node's shared memory
(`dds_segments`), the parameter client of the nodes (`param_client`), ROS parameter files
(`params_file`), the client of the rig's services (`rig_services`: reset, enable) and the
starter's status line (`status_monitor`).

May import: the interface (pendubot_msgs_py), the model and the three node packages; of
pendubot_lab, nothing.
"""
