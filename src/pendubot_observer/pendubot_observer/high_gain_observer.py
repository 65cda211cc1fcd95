"""High-gain observer of the Pendubot joint velocities (docs/design.md).

Per joint i, with y_i the measured angle and phi0 the nominal model acceleration
``D^-1(qhat) ([V, 0] - C(qhat, qdot_hat) qdot_hat - g(qhat))``::

    qhat_i'     = qdot_hat_i + (alpha1 / eps)   (y_i - qhat_i)
    qdot_hat_i' = phi0_i     + (alpha2 / eps^2) (y_i - qhat_i)

Discretisation. With eps = 8 ms and a 2 ms sample the observer is stiff
(dt / eps = 0.25), so its linear part is integrated exactly: over each sample interval
the measurement is interpolated linearly between the two encoder samples (first-order
hold), the model acceleration phi0 is held, and the closed-form solution follows from
the matrix exponential of an augmented system. phi0 is evaluated by a predictor-corrector
(Heun) pass: at the start of the interval, then at the predicted end, averaged. The
voltage used is the one actually applied over the interval (the ``effort[0]`` of the
encoder message), so a disturbance added to the command is seen by the observer.
"""

from __future__ import annotations

import math

import numpy as np

from pendubot_model.model import NOMINAL, PendubotParams, accelerations
from pendubot_model.portable_linalg import expm, scaled

DEFAULT_EPSILON = 0.008
DEFAULT_ALPHA = (2.0, 1.0)
#: Sample intervals whose exact map is kept; more distinct ones start the cache afresh.
MAX_CACHED_INTERVALS = 64


def observer_coefficients(dt: float, eps: float,
                          alpha: tuple[float, float] = DEFAULT_ALPHA) -> np.ndarray:
    """Exact one-interval map of the per-joint observer, (2, 5).

    Row r of the result gives the new (qhat, qdot_hat)[r] as a linear combination of
    (qhat, qdot_hat, y_start, (y_end - y_start) / dt, phi0) for an interval of dt [s].
    Computed with `portable_linalg.expm`, so the map has the same bits on any machine.
    """
    a1, a2 = alpha
    M = [[0.0] * 5 for _ in range(5)]
    M[0][0], M[0][1], M[0][2] = -a1 / eps, 1.0, a1 / eps
    M[1][0], M[1][2], M[1][4] = -a2 / eps ** 2, a2 / eps ** 2, 1.0
    M[2][3] = 1.0
    return np.array(expm(scaled(M, dt))[:2])


class HighGainObserver:
    """Estimates x = (q1, q1dot, q2, q2dot) [rad, rad/s] from encoder angles.

    params: nominal model used for phi0; epsilon: observer time scale [s] (> 0);
    alpha: (alpha1, alpha2) characteristic coefficients (double pole at -1/eps by default);
    max_gap: a sample gap longer than this [s] restarts the observer at the measurement.
    """

    def __init__(self, params: PendubotParams = NOMINAL, epsilon: float = DEFAULT_EPSILON,
                 alpha: tuple[float, float] = DEFAULT_ALPHA, max_gap: float = 0.1) -> None:
        self.params = params
        self.alpha = (float(alpha[0]), float(alpha[1]))
        if not all(math.isfinite(a) and a > 0 for a in self.alpha):
            raise ValueError(f'alpha must be two positive numbers, got {alpha!r}')
        self.max_gap = max_gap
        self._coefficients: dict[float, tuple[float, ...]] = {}
        self.epsilon = DEFAULT_EPSILON
        self.set_epsilon(epsilon)
        self.estimate: tuple[float, float, float, float] | None = None
        self._last_y = (0.0, 0.0)
        self._last_t: float | None = None

    def set_epsilon(self, epsilon: float) -> None:
        """Change eps [s]; refuses a non-finite or non-positive value (state unchanged)."""
        if not (isinstance(epsilon, (int, float)) and math.isfinite(epsilon) and epsilon > 0):
            raise ValueError(f'epsilon must be a positive finite time in s, got {epsilon!r}')
        self.epsilon = float(epsilon)
        self._coefficients.clear()

    def _map(self, dt: float) -> tuple[float, ...]:
        key = round(dt, 12)
        coeffs = self._coefficients.get(key)
        if coeffs is None:
            if len(self._coefficients) >= MAX_CACHED_INTERVALS:  # irregular stamps
                self._coefficients.clear()
            coeffs = tuple(observer_coefficients(dt, self.epsilon, self.alpha).ravel())
            self._coefficients[key] = coeffs
        return coeffs

    def reset(self, t: float, y: tuple[float, float],
              velocity: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """Start at measurement y (2,) [rad] at time t [s] with a velocity guess (2,)."""
        self.estimate = (float(y[0]), float(velocity[0]), float(y[1]), float(velocity[1]))
        self._last_y = (float(y[0]), float(y[1]))
        self._last_t = t
        return np.array(self.estimate)

    def update(self, t: float, y: tuple[float, float], voltage: float) -> np.ndarray:
        """Advance to the sample at time t [s] with angles y (2,) [rad].

        voltage: the voltage [V] applied since the previous sample. Returns the estimate
        (4,) [q1, q1dot, q2, q2dot]. The first call (or one after a gap longer than
        max_gap) starts the observer at the measurement with zero velocity. Non-finite
        inputs or a time going backwards raise ValueError and leave the state unchanged.
        """
        if not (math.isfinite(t) and math.isfinite(y[0]) and math.isfinite(y[1])
                and math.isfinite(voltage)):
            raise ValueError(f'observer input must be finite: t={t!r}, y={y!r}, V={voltage!r}')
        if self.estimate is None or self._last_t is None:
            return self.reset(t, y)
        dt = t - self._last_t
        if dt < 0.0:
            raise ValueError(f'sample time went backwards: {t!r} after {self._last_t!r}')
        if dt == 0.0 or dt > self.max_gap:
            return self.reset(t, y) if dt > 0.0 else np.array(self.estimate)
        c = self._map(dt)
        p = self.params
        q1, w1, q2, w2 = self.estimate
        y1s, y2s = self._last_y
        s1, s2 = (y[0] - y1s) / dt, (y[1] - y2s) / dt
        # Predictor: phi0 at the start of the interval.
        f1, f2 = accelerations(q1, w1, q2, w2, voltage, p)
        pq1 = c[0] * q1 + c[1] * w1 + c[2] * y1s + c[3] * s1 + c[4] * f1
        pw1 = c[5] * q1 + c[6] * w1 + c[7] * y1s + c[8] * s1 + c[9] * f1
        pq2 = c[0] * q2 + c[1] * w2 + c[2] * y2s + c[3] * s2 + c[4] * f2
        pw2 = c[5] * q2 + c[6] * w2 + c[7] * y2s + c[8] * s2 + c[9] * f2
        # Corrector: phi0 averaged with its value at the predicted end.
        g1, g2 = accelerations(pq1, pw1, pq2, pw2, voltage, p)
        f1, f2 = 0.5 * (f1 + g1), 0.5 * (f2 + g2)
        self.estimate = (
            c[0] * q1 + c[1] * w1 + c[2] * y1s + c[3] * s1 + c[4] * f1,
            c[5] * q1 + c[6] * w1 + c[7] * y1s + c[8] * s1 + c[9] * f1,
            c[0] * q2 + c[1] * w2 + c[2] * y2s + c[3] * s2 + c[4] * f2,
            c[5] * q2 + c[6] * w2 + c[7] * y2s + c[8] * s2 + c[9] * f2,
        )
        self._last_y = (float(y[0]), float(y[1]))
        self._last_t = t
        return np.array(self.estimate)
