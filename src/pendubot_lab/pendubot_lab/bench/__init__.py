"""Benchmarks of the lab, one module per section (the ``bench`` tool).

May import: everything below it in pendubot_lab (`studies`, `view`, `cli`, `loop`,
`recording`, `rig`), the node packages, the interface and the model; not `tools`.
"""
