"""Command-line tools of the lab, installed as console scripts: each a thin ``main`` that
reads its options and calls the wings.

May import: every wing of pendubot_lab, the node packages, the interface and the model.
Nothing imports it.
"""
