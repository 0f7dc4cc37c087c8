"""Gaussian RBF network of the position controller and its adaptation, eqs. (11)-(12), (22)-(24).

The network estimates the lumped unknown acceleration F (d1, drag, mass error)
of docs/controllers.md#rbf-network:

    Phi_j = exp(-||xbar - c_j||^2 / rho_j^2),     Fhat = W^T Phi,

with ``W`` (n x 3), ``c`` (n x n_in), ``rho`` (n). With ``tau = tanh(a2 s1)``
(3-vector) and ``g = W tau`` (n-vector), the adaptation laws with the signs
docs/controllers.md#adaptation-laws fixes (the paper's d/dx read as d/dt, ``a = ... + Fhat``) are

    dW_ji/dt   = a4 Phi_j tau_i                                   (22)
    dc_jk/dt   = a5 g_j dPhi_j/dc_jk  = a5 g_j Phi_j 2 (xbar_k - c_jk) / rho_j^2   (23)
    drho_j/dt  = a6 g_j dPhi_j/drho_j = a6 g_j Phi_j 2 ||xbar - c_j||^2 / rho_j^3  (24)

i.e. each parameter moves along the gradient of ``tau . Fhat``. All three
derivatives are evaluated at the state at t and applied by one explicit Euler
step over h. Then each rho_j is projected back onto its own side of the band
|rho| < rho_min: rho_j >= rho_min if it was positive, <= -rho_min if negative
(the projected flow stops at the edge; a width never jumps through 0). The
initial draw is projected onto |rho| >= rho_min keeping its sign (0 goes to
+rho_min). Only rho^2 enters Phi, so the paper preset's negative widths are
legitimate.

Two implementations with the same interface: :class:`RBFNet` (plain Python
lists, used by the controller) and :class:`RBFNetNumpy` (numpy, kept as the
benchmark and as an independent reference). For 9 neurons x 12 inputs the
plain-Python step (estimate + adaptation) measured 16-20 us against 25-27 us
for an equally careful numpy version (medians of 7 timeit runs of 20000
steps, ``python -m controller_fmu.laws.rbf``): numpy's per-call overhead on
9 x 12 arrays outweighs its arithmetic, hence the choice.
"""

from __future__ import annotations

import math

import numpy as np

PRESET_PAPER = 0
PRESET_ACTIVE = 1
PRESETS = {PRESET_PAPER: "paper", PRESET_ACTIVE: "active"}


def draw_initial(n_neurons: int, n_inputs: int, preset: int, seed: int, rho_min: float):
    """Seeded initial network of a preset (docs/controllers.md#presets).

    One ``numpy.random.default_rng(seed)`` draws, in this order, the centres
    ``c`` (uniform [-1, 1], shape n x n_in), the widths ``rho`` and, for the
    paper preset only, the weights ``W``:

    - ``paper`` (0): rho uniform [-1, 1], W uniform [-1, 1] (n x 3);
    - ``active`` (1): rho uniform [2, 4], W = 0.

    The drawn widths are projected onto |rho| >= rho_min like every later
    update (a width drawn near 0 would make the adaptation divide by ~0).

    Parameters
    ----------
    n_neurons, n_inputs : int
        Network size.
    preset : int
        0 = paper, 1 = active.
    seed : int
        Seed of the generator (>= 0).
    rho_min : float
        Width floor (> 0).

    Returns
    -------
    W, c, rho : list of list of float, list of list of float, list of float
    """
    if preset not in PRESETS:
        raise ValueError(
            f"parameter preset={preset!r} is invalid: it must be 0 (paper) or 1 (active)"
        )
    rng = np.random.default_rng(seed)
    c = rng.uniform(-1.0, 1.0, (n_neurons, n_inputs))
    if preset == PRESET_PAPER:
        rho = rng.uniform(-1.0, 1.0, n_neurons)
        W = rng.uniform(-1.0, 1.0, (n_neurons, 3))
    else:
        rho = rng.uniform(2.0, 4.0, n_neurons)
        W = np.zeros((n_neurons, 3))
    rho_l = [project_rho(float(r), rho_min) for r in rho]
    return W.tolist(), c.tolist(), rho_l


def project_rho(r: float, rho_min: float) -> float:
    """Projection onto |r| >= rho_min, keeping the sign (0 maps to +rho_min)."""
    if r >= rho_min or r <= -rho_min:
        return r
    return -rho_min if r < 0.0 else rho_min


class RBFNet:
    """Plain-Python Gaussian RBF network with the adaptation of eqs. (22)-(24).

    Parameters
    ----------
    W : sequence of sequence of float
        Output weights, n x 3.
    c : sequence of sequence of float
        Centres, n x n_in.
    rho : sequence of float
        Widths, n (projected onto |rho| >= rho_min).
    rho_min : float
        Width floor of the projection.

    Notes
    -----
    :meth:`estimate` keeps Phi and the offsets xbar - c_j of its call;
    :meth:`adapt` uses them, so call ``estimate`` then ``adapt`` with the same
    state (the controller does, docs/timing.md#controllers).
    """

    def __init__(self, W, c, rho, rho_min: float):
        self.rho_min = float(rho_min)
        self.set_arrays(W, c, rho)

    # -- state --------------------------------------------------------------
    def set_arrays(self, W, c, rho):
        n = len(rho)
        if len(W) != n or len(c) != n or any(len(w) != 3 for w in W):
            raise ValueError(f"RBF state: W must be {n} x 3 and c must have {n} rows")
        n_in = len(c[0]) if n else 0
        if any(len(cj) != n_in for cj in c):
            raise ValueError("RBF state: every centre must have the same length")
        self.n = n
        self.n_in = n_in
        self.W = [[float(x) for x in w] for w in W]
        self.c = [[float(x) for x in cj] for cj in c]
        self.rho = [project_rho(float(r), self.rho_min) for r in rho]
        self.phi = [0.0] * n
        self._d2 = [0.0] * n
        self._x = None

    def get_state(self) -> dict:
        """JSON-serialisable copy of W, c, rho (lists of floats)."""
        return {
            "W": [list(w) for w in self.W],
            "c": [list(cj) for cj in self.c],
            "rho": list(self.rho),
        }

    def set_state(self, state: dict):
        """Restore W, c, rho from :meth:`get_state` output."""
        if len(state["rho"]) != self.n or len(state["c"][0]) != self.n_in:
            raise ValueError(
                f"RBF state has {len(state['rho'])} neurons x {len(state['c'][0])} inputs, "
                f"this network {self.n} x {self.n_in}"
            )
        self.set_arrays(state["W"], state["c"], state["rho"])

    # -- evaluation -----------------------------------------------------------
    def estimate(self, xbar) -> tuple[float, float, float]:
        """Phi at ``xbar`` and Fhat = W^T Phi.

        ``||xbar - c_j||`` comes from :func:`math.dist` (one C call per neuron).

        Parameters
        ----------
        xbar : sequence of float
            Network input (length n_in); kept (not copied) for :meth:`adapt`.

        Returns
        -------
        (F0, F1, F2) : tuple of float
        """
        exp, dist = math.exp, math.dist
        f0 = f1 = f2 = 0.0
        phi, d2s = self.phi, self._d2
        j = 0
        for cj, r, w in zip(self.c, self.rho, self.W):  # noqa: B905
            d = dist(xbar, cj)
            d2 = d * d
            p = exp(-d2 / (r * r))
            phi[j] = p
            d2s[j] = d2
            j += 1
            f0 += w[0] * p
            f1 += w[1] * p
            f2 += w[2] * p
        self._x = xbar
        return f0, f1, f2

    def adapt(self, h: float, t0: float, t1: float, t2: float, a4: float, a5: float, a6: float):
        """One explicit Euler step of eqs. (22)-(24) from the last :meth:`estimate`.

        Every derivative uses the state at t (W before its own update).

        Parameters
        ----------
        h : float
            Step (s).
        t0, t1, t2 : float
            tanh(a2 s1), component-wise.
        a4, a5, a6 : float
            Adaptation gains of W, c and rho.
        """
        x = self._x
        if x is None:
            raise RuntimeError("RBFNet.adapt called before estimate")
        self._x = None
        rho_min = self.rho_min
        ha4, ha5, ha6 = h * a4, h * a5, h * a6
        C, R = self.c, self.rho
        j = 0
        for p, w, r, d2 in zip(self.phi, self.W, R, self._d2):  # noqa: B905
            g = w[0] * t0 + w[1] * t1 + w[2] * t2  # (W tau)_j at t
            hp = ha4 * p
            w[0] += hp * t0
            w[1] += hp * t1
            w[2] += hp * t2
            gp2 = 2.0 * g * p
            if gp2 != 0.0:
                r2 = r * r
                kc = ha5 * gp2 / r2
                C[j] = [a + kc * (b - a) for a, b in zip(C[j], x)]  # noqa: B905
                rn = r + ha6 * gp2 * d2 / (r2 * r)
                # stay on rho's side of the band |rho| < rho_min (the projected flow stops
                # at its edge; a width never jumps through 0 to the other sign)
                if r > 0.0:
                    R[j] = rn if rn > rho_min else rho_min
                else:
                    R[j] = rn if rn < -rho_min else -rho_min
            j += 1

    def phi_sum(self) -> float:
        """Sum of the activations of the last :meth:`estimate`."""
        return sum(self.phi)


class RBFNetNumpy:
    """numpy version of :class:`RBFNet` (same interface and arithmetic order up to rounding).

    Kept for the speed comparison and as an independent reference in tests.
    """

    def __init__(self, W, c, rho, rho_min: float):
        self.rho_min = float(rho_min)
        self.W = np.array(W, dtype=float)
        self.c = np.array(c, dtype=float)
        r = np.array(rho, dtype=float)
        self.rho = np.where(np.abs(r) >= rho_min, r, np.where(r < 0, -rho_min, rho_min))
        self.phi = np.zeros(len(r))
        self._d = None
        self._d2 = None

    def get_state(self) -> dict:
        return {"W": self.W.tolist(), "c": self.c.tolist(), "rho": self.rho.tolist()}

    def set_state(self, state: dict):
        self.__init__(state["W"], state["c"], state["rho"], self.rho_min)

    def estimate(self, xbar):
        d = np.asarray(xbar, dtype=float) - self.c
        d2 = np.einsum("ij,ij->i", d, d)
        self.phi = np.exp(-d2 / (self.rho * self.rho))
        self._d, self._d2 = d, d2
        return tuple((self.phi @ self.W).tolist())

    def adapt(self, h, t0, t1, t2, a4, a5, a6):
        tau = np.array((t0, t1, t2))
        p, r = self.phi, self.rho
        gp2 = 2.0 * (self.W @ tau) * p
        r2 = r * r
        dW = a4 * np.outer(p, tau)
        dc = (a5 * gp2 / r2)[:, None] * self._d
        dr = a6 * gp2 * self._d2 / (r2 * r)
        self.W += h * dW
        self.c += h * dc
        m = self.rho_min
        self.rho = np.where(r > 0, np.maximum(r + h * dr, m), np.minimum(r + h * dr, -m))

    def phi_sum(self) -> float:
        return float(self.phi.sum())


def benchmark(n_neurons: int = 9, n_inputs: int = 12, repeat: int = 7, number: int = 20000):
    """Median per-step cost (estimate + adapt) of both implementations, in microseconds."""
    import timeit

    W, c, rho = draw_initial(n_neurons, n_inputs, PRESET_ACTIVE, 1, 0.1)
    W = np.random.default_rng(2).uniform(-1, 1, (n_neurons, 3)).tolist()
    xbar = np.random.default_rng(3).uniform(-1, 1, n_inputs).tolist()
    out = {}
    for name, cls in (("python", RBFNet), ("numpy", RBFNetNumpy)):
        net = cls(W, c, rho, 0.1)

        def one(net=net):
            net.estimate(xbar)
            net.adapt(1e-3, 0.1, -0.2, 0.3, 5.0, 0.5, 0.5)

        times = timeit.repeat(one, repeat=repeat, number=number)
        out[name] = sorted(times)[len(times) // 2] / number * 1e6
    return out


if __name__ == "__main__":  # pragma: no cover - manual benchmark
    for k, v in benchmark().items():
        print(f"{k:7s} {v:6.2f} us per step (estimate + adapt, 9 x 12)")
