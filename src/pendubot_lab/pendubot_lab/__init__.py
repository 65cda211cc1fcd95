"""Running, recording, viewing and studying the Pendubot lab, in wings by job.

From the top down; a wing imports only wings below it (tests/test_package_layout.py checks):

- `tools`: the console entry points, thin;
- `bench`: the benchmarks; `course`: the lab course (a student's own rig); `learning`:
  the lab as a Gymnasium environment;
- `studies`: the thesis experiment, robustness, the scorecard, metrics and figures;
- `view`: the live view (Foxglove); `cli`: the options and refusals the tools share;
- `loop`: the in-process loop and ensembles; `recording`: recorder, bags, reading them;
  `rig`: starting and watching the node processes.
"""
