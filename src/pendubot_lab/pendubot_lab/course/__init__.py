"""The lab course: each student on a rig of their own, drawn from their id and a course
secret (`student_rig`); the exercises, one module each (``*_exercise``, by id in
`exercises`); the hanging arm's excitation and its recording for identification
(`excitation`).

May import: the interface, the model, the node packages, and of pendubot_lab the `studies`,
`loop`, `recording` and `rig` wings.
"""
