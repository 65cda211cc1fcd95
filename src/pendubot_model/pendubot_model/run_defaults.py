"""The lab's sampling and sensing defaults: the one place every part of a run takes them from.

The sim node's parameter defaults and ranges, the in-process loop's ``LoopConfig``, the
starter's and the tools' options and the experiment's cases all derive from these, and
both the sim node and the in-process loop turn a rate into a sample period with
`sample_period_ns`. That is part of why the graph in lockstep and the in-process loop take
the same samples: they cannot disagree on the period.
"""

from __future__ import annotations

import math

#: Sample rate of the encoders, the observer and the amplifier command [Hz] (the lab's).
SAMPLE_RATE_HZ = 500.0
#: Rates a run may use [Hz] (inclusive).
SAMPLE_RATE_RANGE_HZ = (50.0, 5000.0)
#: Encoder resolution [counts/rev] of both joints (the lab's arm).
ENCODER_COUNTS_PER_REV = 1250
#: Resolutions a run may use [counts/rev] (inclusive).
ENCODER_COUNTS_RANGE = (4, 1 << 24)


def sample_period_ns(rate_hz: float) -> int:
    """Sample period [ns] of ``rate_hz`` [Hz], rounded to the nanosecond.

    ValueError unless ``rate_hz`` is finite and within `SAMPLE_RATE_RANGE_HZ`.
    """
    low, high = SAMPLE_RATE_RANGE_HZ
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz)
            and low <= rate_hz <= high):
        raise ValueError(f'rate must be between {low:g} Hz and {high:g} Hz, got {rate_hz!r}')
    return round(1e9 / rate_hz)
