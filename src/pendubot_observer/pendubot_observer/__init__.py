"""High-gain observer of the Pendubot joint velocities."""
