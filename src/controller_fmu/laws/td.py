"""Linear second-order tracking differentiator.

docs/controllers.md#tracking-differentiator.

    ddx = -r^2 (x - v) - 2 r dx

a critically damped filter of bandwidth r (double pole at -r) that gives a
smooth copy x of the input v together with its rate dx and acceleration ddx.
Explicit Euler over the step h; stable for h r < 2 (the Euler map has the
double eigenvalue 1 - h r).

Timing (docs/timing.md#controllers): :meth:`TD2.step` returns (x, dx, ddx) at t, ddx evaluated
with the input at t, then advances (x, dx) to t + h. The filter starts at its
first input at rest: x = v, dx = 0, so its first acceleration is 0 too.
"""

from __future__ import annotations

import math


class TD2:
    """Second-order linear tracking differentiator.

    Parameters
    ----------
    bandwidth : float
        r in rad/s (> 0).
    """

    __slots__ = ("r", "x", "dx", "started")

    def __init__(self, bandwidth: float):
        if not (math.isfinite(bandwidth) and bandwidth > 0.0):
            raise ValueError(
                f"parameter td_bandwidth={bandwidth!r} is invalid: it must be finite and > 0"
            )
        self.r = float(bandwidth)
        self.x = 0.0
        self.dx = 0.0
        self.started = False

    def step(self, v: float, h: float) -> tuple[float, float, float]:
        """Filtered value, rate and acceleration at t for input ``v``; then advance by h.

        Parameters
        ----------
        v : float
            Input at t.
        h : float
            Step (s); ``h * bandwidth`` must stay below 2.

        Returns
        -------
        (x, dx, ddx) : tuple of float
        """
        r = self.r
        if not self.started:
            self.x, self.dx, self.started = v, 0.0, True
        if h * r >= 2.0:
            raise ValueError(
                f"tracking differentiator unstable: step h={h!r} s times td_bandwidth={r!r} rad/s "
                f"is {h * r:.3g}, it must be < 2"
            )
        x, dx = self.x, self.dx
        ddx = -r * r * (x - v) - 2.0 * r * dx
        self.x = x + h * dx
        self.dx = dx + h * ddx
        return x, dx, ddx

    def get_state(self) -> dict:
        return {"x": self.x, "dx": self.dx, "started": self.started}

    def set_state(self, state: dict):
        self.x = float(state["x"])
        self.dx = float(state["dx"])
        self.started = bool(state["started"])
