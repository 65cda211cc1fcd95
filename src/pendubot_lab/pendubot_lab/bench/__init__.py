"""Benchmarks of the lab, one module per section (the ``bench`` tool)."""
