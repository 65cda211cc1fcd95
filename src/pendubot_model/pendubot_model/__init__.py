"""Nominal Pendubot model (ROS-free): parameters, dynamics, linearisation, the lab defaults of
a run and portable linear algebra.
"""
