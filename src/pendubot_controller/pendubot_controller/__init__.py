"""Pendubot swing-up and balance supervisor: linear, integral, conditional integrator."""
