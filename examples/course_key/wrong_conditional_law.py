"""A typical wrong answer to ``conditional``: the lab's built-in conditional law handed in
as one's own (a subclass of it), which the exercise does not take."""

from __future__ import annotations

from pendubot_controller.laws import ConditionalLaw


class BuiltInConditional(ConditionalLaw):
    """The built-in law under another name."""
