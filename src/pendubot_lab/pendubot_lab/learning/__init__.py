"""Learning control on the rig: the lab as a Gymnasium environment (`env`), and the
policy as what the lab runs, a balance law or a whole controller (`action_law`).

Importing it registers ``PendubotLab-v0`` with gymnasium:
``gymnasium.make('PendubotLab-v0', task='balance', disturbance=-1.6)``.

May import: the interface, the model, the node packages, and of pendubot_lab the `loop`
wing.
"""

from __future__ import annotations

import gymnasium

ENV_ID = 'PendubotLab-v0'

if ENV_ID not in gymnasium.registry:
    gymnasium.register(ENV_ID, entry_point='pendubot_lab.learning.env:PendubotLabEnv')
