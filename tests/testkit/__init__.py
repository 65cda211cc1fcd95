"""The test kit: what the test modules share, so that no test module imports another.

- `waiting`: `wait_until` (poll a condition, optionally spinning a probe between looks),
  `after` (a condition that holds once some seconds have passed) and `read_until` (a
  process's output up to a matching line).
- `processes`: processes the tests start (`spawn`, `stop_group`, `alive`, `gone_within`)
  and the pytest plugin that fails a session which leaves a process of the project
  running; conftest.py registers it.
- `markers`: the markers ``unit``, ``graph`` and ``slow``, and the check that a test
  marked ``unit`` starts no process and no ROS context.
- `rig`: the rig as a user starts it: the scripts, the starter's output, the recorded
  topics, and `domain_id` (the ROS domain of this test session).
- `graph`: the graph harness, `GraphRun` (the graph's processes and a probe recording
  them), and the balance checks on what it recorded.
- `faults`: `FaultRun`, a `GraphRun` that kills, stops and restarts nodes, and the checks
  of the fault tests.
- `inprocess`: the lab's nodes built in the test process, unspun.
- `core`: the cached closed-loop runs and the analysis of the ROS-free core's tests.
- `strategies`: hypothesis strategies of loop messages, for the fuzz and wire tests.
- `environments`: the BLAS kernels and SIMD settings the reproducibility tests run in.
- `notebooks`: `run_notebook` (a notebook of the docs run top to bottom with nbclient on
  the venv's ipykernel, a time limit a cell) and `cell_text` (what its cells printed).

A module of the kit holds no tests; it imports none of the test modules.
"""
