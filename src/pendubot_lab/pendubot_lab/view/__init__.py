"""The live view: a rig served to Foxglove.

Holds the view node (`live_view`) and its server callbacks (`listener`), its 3D scene and
the URDF arm's frame transforms (`scene`), the rig's parameters as Foxglove parameters
(`rig_parameters`) and a small Foxglove client for tests and benchmarks (`client`).

May import: the interface, the model, and of pendubot_lab the `rig` and `recording` wings.
"""
