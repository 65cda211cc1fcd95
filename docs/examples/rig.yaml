# A rig described by a ROS parameter file (the layout of `param_tool.py dump`):
#   scripts/run -- --params-file docs/examples/rig.yaml
# The starter takes its clock, rate, law, swing-up, mu and disturbance from here unless they
# are given as options, and refuses a value a node would refuse before any node starts.
/pendubot_sim:
  ros__parameters:
    clock_mode: lockstep
    hidden_torque: 0.3
    viscous: [0.002, 0.0]
/pendubot_observer:
  ros__parameters:
    epsilon: 0.008
/pendubot_controller:
  ros__parameters:
    integrator_mode: conditional
    law.mu: 0.15
    disturbance_voltage: -1.6
    swing_up_method: energy
