"""Topic names, joint names, QoS profiles and message/numpy conversions of the Pendubot lab."""
