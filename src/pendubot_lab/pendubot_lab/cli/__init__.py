"""What the command-line tools share: refusing bad option values before anything starts.

- `option_refusals`: the one-line refusal of a bad option value (`LabArgumentParser`,
  ranges, namespaces, domain ids, ports, commands, outputs);
- `parameter_checks`: an option or a ``-p`` ROS argument that becomes a node parameter,
  checked against the node's own declaration, and a balance law against the supervisor.

May import: the interface, the model, the node packages, and of pendubot_lab the `rig` and
`recording` wings.
"""
