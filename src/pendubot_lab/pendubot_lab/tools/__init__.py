"""Command-line tools of the lab (installed as console scripts)."""
