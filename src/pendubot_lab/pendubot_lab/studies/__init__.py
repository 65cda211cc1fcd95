"""Studies of the lab: the thesis experiment, robustness, the scorecard, metrics and figures.

Holds the thesis's cases (`thesis`), the experiment (`experiment`, `experiment_runs`,
`experiment_command`; a case recorded from the graph: `case_recording`), the robustness
benchmark (`robustness`), the scorecard of a law (`scorecard`, `scorecard_report`), metrics
(`metrics`, `offset_decay`), figures (`figures`) and what a run wrote to its output
folder (`output_folder`).

May import: the interface, the model, the node packages, and of pendubot_lab the `loop`,
`recording` and `rig` wings.
"""
