"""What the command-line tools share: the options several take, and refusing bad values.

- `shared_options`: the options several tools take (``--namespace``, ``--domain-id``,
  ``--clock``, ``--rate``, ``--nice``, ``--workers``, ``--dask-scheduler``), each declared
  once with its help, default and check;
- `option_refusals`: the one-line refusal of a bad option value (`LabArgumentParser`,
  ranges, namespaces, domain ids, ports, commands, outputs);
- `parameter_checks`: an option or a ``-p`` ROS argument that becomes a node parameter,
  checked against the node's own declaration, and a balance law against the supervisor.

May import: the interface, the model, the node packages, and of pendubot_lab the `rig` and
`recording` wings.
"""
