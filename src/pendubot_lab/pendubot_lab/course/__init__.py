"""The lab course: each student on a rig of their own, drawn from their id and a course
secret (`student_rig`); the exercises, one module each (``*_exercise``, by id in
`exercises`); the hanging arm's excitation and its recording for identification
(`excitation`).

- `student_rig`: the rig and target drawn for a student, the course secret;
- `grading`: what every check gives back (criteria with their spread and threshold);
- `exercises`: EXERCISES, id -> Exercise;
- `law_submission`: law submissions (law.py[:Class] or YAML) and their ensemble runs on a
  student's rig, measured on the encoders (what balance, integral and conditional share);
- `balance_exercise`, `integral_exercise`, `conditional_exercise`, `identify_exercise`,
  `swing_up_exercise`: one exercise each;
- `excitation`: the hanging arm's excitation for identification;
- `report`: report.md, report.json and the figure of a check;
- `roster`: checks with a time limit in a process of their own, rosters and grades.csv
  (workers or Dask).

May import: the interface, the model, the node packages, and of pendubot_lab the `studies`,
`loop`, `recording` and `rig` wings.
"""
