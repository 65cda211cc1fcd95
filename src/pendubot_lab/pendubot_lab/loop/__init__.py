"""The in-process loop: the graph's three nodes as one function, and ensembles of runs.

Holds the closed loop (`closed_loop`: `LoopConfig`, `simulate`), ensembles of perturbed runs
on a pool or Dask (`ensemble`) and the progress bar over them (`progress_bar`), settings by
name (`overrides`) and the translation of a `LoopConfig` into the graph's node parameters
(`graph_config`).

May import: the interface, the model and the three node packages; of pendubot_lab, nothing.
No ROS graph runs here.
"""
