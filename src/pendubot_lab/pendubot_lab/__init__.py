"""Running, recording, viewing and analysing the Pendubot lab: graph starter, parameter tool,
recorder, live view, in-process loop, experiment, figures, benchmarks, soak and robustness.
"""
