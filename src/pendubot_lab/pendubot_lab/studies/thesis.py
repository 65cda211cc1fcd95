"""The thesis's experiment in one place: its disturbance and the balance laws it compares.

Chapter 4 balances the Pendubot at q1 = 75 deg against a constant -1.6 V at the motor with
linear state feedback, traditional integral action and the conditional integrator at
mu = 0.25 and 0.15 (figures 4.3-4.5). The experiment (experiment.py), the robustness
benchmark (robustness.py) and the scorecard (scorecard.py) take their cases from here, and
the tools and benchmarks the disturbance and the conditional law's defaults.
"""

from __future__ import annotations

from pendubot_controller.laws import ConditionalLaw
from pendubot_model.param_spec import ParamSpec

#: The thesis's constant disturbance at the motor [V] (this model's sign convention).
THESIS_DISTURBANCE = -1.6
#: The conditional law's parameters by name as the law declares them (mu [-], gamma
#: [1/s]); their defaults, mu = 0.25 and gamma = 1, are the thesis's.
CONDITIONAL_PARAMETERS: dict[str, ParamSpec] = {spec.name: spec
                                               for spec in ConditionalLaw.parameters}
#: The thesis's laws: key -> (label, balance law spec, mu), in the order of its figures.
THESIS_LAWS: dict[str, tuple[str, str, float]] = {
    'none': ('linear', 'none', 0.25),
    'integral': ('integral', 'integral', 0.25),
    'conditional_mu0.25': ('conditional mu = 0.25', 'conditional', 0.25),
    'conditional_mu0.15': ('conditional mu = 0.15', 'conditional', 0.15),
}
