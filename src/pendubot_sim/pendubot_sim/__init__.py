"""Pendubot plant model and simulator node: dynamics, encoders, amplifier."""
