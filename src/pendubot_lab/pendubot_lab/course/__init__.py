"""The lab course: each student on a rig of their own, drawn from their id and a course
secret (`student_rig`).

May import: the interface, the model, the node packages, and of pendubot_lab the `studies`,
`loop`, `recording` and `rig` wings.
"""
