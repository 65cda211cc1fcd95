"""What the command-line tools share: options every tool takes and their refusals.

Holds the checks that refuse a bad option or node parameter before anything starts
(`option_checks`).

May import: the interface, the model, the node packages, and of pendubot_lab the `rig` and
`recording` wings.
"""
