"""Pendubot simulator node: the arm with its plant effects, the amplifier and the encoders."""
