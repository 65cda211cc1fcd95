"""The lab's swing-ups, one strategy a module, and what they share.

The supervisor (supervisor.py) runs the phases; it settles the arm and swings up again when
a swing-up is not caught within ``swing_up_timeout``, whichever the strategy. A strategy
says, for its swing-up, when the arm is ready to swing (the supervisor judges whether it
rests, from the angles), when a swing-up is caught, the voltage while swinging up and
while settling, what holds the arm right after the catch, and what it changes after a miss.

- ``pfl``: `PflStrategy` (``swing_up_method = 'pfl'``), the thesis's partial feedback
  linearisation of link 1 towards the target (`pfl_voltage`, `SwingUpGains`), caught in
  the angle window, settled by the brake on link 1 with its input-error observer and an
  integral of link 1's angle error; thrown again with the torque that settle found and a
  stiffness moved against the last miss.
- ``energy``: `EnergyStrategy` (``'energy'``, docs/swing-up.md), energy pumping of link 2
  (`EnergySwingUp`, `EnergyGains`) with an estimate of link 2 (`LinkTwoEstimate`), caught
  in the capture law's basin, held by the capture law for ``capture_time``, retried with
  another energy target after a timeout.
- ``capture``: the energy swing-up's catch test (`in_capture_basin`) and the capture law
  (`PflCapture`).
- ``shared``: the feedback linearisation of link 1 (`pfl_terms`, ...), its input-error
  observer (`LinkOneDisturbance`), the settle's brake (`settle_brake`), link 2's energy,
  `hanging_still` and the rest watch (`RestWatch`).

Each strategy is a `swing_up_api.SwingUp`, registered by name in the entry-point group
``pendubot_controller.swing_ups`` (the package's setup.py) as a swing-up of one's own is; the
supervisor builds the one its ``swing_up_method`` names. This module holds nothing else.
"""
