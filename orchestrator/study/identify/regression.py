"""The regression of Algorithm 1 (pure): Z and Ẋ from a record, least squares, the
stopping criterion, and the checks of G."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orchestrator.study.identify.options import PAPER_J
from orchestrator.study.metrics import DEFAULT_ROLES, Roles

#: measured state x_l = [phi theta psi p q r] (plant outputs)
STATE_COLUMNS = ("phi_m", "theta_m", "psi_m", "p_m", "q_m", "r_m")
#: measured rates x4, differenced for ẋ4
RATE_COLUMNS = ("p_m", "q_m", "r_m")
#: torque the plant applied over [t_k, t_{k+1}) (after rotor clipping)
TORQUE_COLUMNS = ("Mx_act", "My_act", "Mz_act")
SATURATED_COLUMN = "saturated"

#: G with a condition number above this is refused (as the AttitudeMFISMC FMU does)
COND_MAX = 1e6


class IdentificationError(RuntimeError):
    """Algorithm 1 stopped before it finished.

    Attributes
    ----------
    iteration : int
        The experiment concerned (0 = the PID experiment).
    iterations : tuple of Iteration
        The experiments completed before the failure.
    """

    def __init__(self, message: str, iteration: int, iterations: tuple = ()):
        super().__init__(message)
        self.iteration = iteration
        self.iterations = tuple(iterations)


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Samples:
    """Regression data of one experiment.

    Attributes
    ----------
    Z : numpy.ndarray
        N x 9: row k is [x_l(t_k), M_applied over [t_k, t_{k+1})].
    xdot : numpy.ndarray
        N x 3: (x4(t_{k+1}) − x4(t_k)) / h_k.
    n_candidates : int
        Rows with a forward difference (record length − 1).
    n_saturated : int
        Candidates dropped because a rotor clipped during the step.
    n_nonfinite : int
        Other candidates dropped because a value was not finite.
    """

    Z: np.ndarray
    xdot: np.ndarray
    n_candidates: int
    n_saturated: int
    n_nonfinite: int

    @property
    def n(self) -> int:
        """Number of samples kept."""
        return int(self.Z.shape[0])


def _column(record, name: str) -> np.ndarray:
    names = record.dtype.names or ()
    if name not in names:
        raise KeyError(
            f"the record has no column {name!r} (identification needs the plant's measured "
            f"states, applied torques and saturation flag)"
        )
    return np.asarray(record[name], dtype=float)


def regressors(record, roles: Roles = DEFAULT_ROLES) -> Samples:
    """Build Z and Ẋ from a master record, row timing per docs/timing.md, The record.

    Parameters
    ----------
    record : numpy structured array
        ``time`` and the plant's ``phi_m theta_m psi_m p_m q_m r_m``,
        ``Mx_act My_act Mz_act`` and ``saturated`` columns (prefixed with the plant's
        component name).
    roles : Roles
        Component names; only ``roles.plant`` is used.

    Returns
    -------
    Samples
        Row k of Z is [x_l(t_k), M_act(k)], of Ẋ the forward difference
        (x4(t_{k+1}) − x4(t_k)) / (t_{k+1} − t_k), for every k < N − 1 whose
        ``saturated`` flag is 0 and whose values are finite.

    Raises
    ------
    KeyError
        When a needed column is missing.
    ValueError
        When the record has fewer than two rows or its time is not increasing.
    """
    pl = roles.plant
    t = _column(record, "time")
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"record: needs at least 2 rows for a forward difference, got {t.size}")
    h = np.diff(t)
    if not np.all(h > 0):
        raise ValueError("record: time must increase strictly from row to row")
    xl = np.column_stack([_column(record, f"{pl}.{c}") for c in STATE_COLUMNS])
    rates = xl[:, 3:]
    torque = np.column_stack([_column(record, f"{pl}.{c}") for c in TORQUE_COLUMNS])
    sat = _column(record, f"{pl}.{SATURATED_COLUMN}")[:-1]

    Z = np.hstack([xl[:-1], torque[:-1]])
    xdot = np.diff(rates, axis=0) / h[:, None]
    saturated = np.isfinite(sat) & (sat != 0)
    finite = np.isfinite(Z).all(axis=1) & np.isfinite(xdot).all(axis=1) & np.isfinite(sat)
    keep = finite & ~saturated
    return Samples(
        Z=_frozen(Z[keep]),
        xdot=_frozen(xdot[keep]),
        n_candidates=int(Z.shape[0]),
        n_saturated=int(np.count_nonzero(saturated)),
        n_nonfinite=int(np.count_nonzero(~finite & ~saturated)),
    )


def least_squares(Z, xdot) -> tuple[np.ndarray, np.ndarray]:
    """Θ = argmin ‖Z·Θ − Ẋ‖_F, and [F1 G] = Θᵀ.

    Parameters
    ----------
    Z : array_like, shape (N, 9)
        Regressors [x_l, M].
    xdot : array_like, shape (N, 3)
        ẋ4 samples.

    Returns
    -------
    F1 : numpy.ndarray, shape (3, 6)
    G : numpy.ndarray, shape (3, 3)

    Raises
    ------
    ValueError
        On wrong shapes, fewer than 9 samples, non-finite values, or a Z of rank
        below 9 (a regressor the flight did not excite).
    """
    Z = np.asarray(Z, dtype=float)
    xdot = np.asarray(xdot, dtype=float)
    if Z.ndim != 2 or Z.shape[1] != 9:
        raise ValueError(f"Z must be N x 9 ([x_l, M]), got shape {Z.shape}")
    if xdot.ndim != 2 or xdot.shape[1] != 3:
        raise ValueError(f"xdot must be N x 3, got shape {xdot.shape}")
    if Z.shape[0] != xdot.shape[0]:
        raise ValueError(f"Z has {Z.shape[0]} rows but xdot has {xdot.shape[0]}: must be equal")
    if Z.shape[0] < 9:
        raise ValueError(
            f"least squares needs at least 9 samples for 9 regressors, got {Z.shape[0]}"
        )
    if not (np.isfinite(Z).all() and np.isfinite(xdot).all()):
        raise ValueError("Z and xdot must be finite")
    theta, _, rank, _ = np.linalg.lstsq(Z, xdot, rcond=None)
    if rank < 9:
        raise ValueError(
            f"Z has rank {rank} < 9: the experiment does not excite every regressor "
            f"[phi theta psi p q r Mx My Mz]"
        )
    FG = theta.T  # Θ (9 x 3) is [F1 G]ᵀ
    return _frozen(FG[:, :6]), _frozen(FG[:, 6:])


def stack_fg(m) -> np.ndarray:
    """[F1 G] (3 x 9) from a (F1, G) pair or a 3 x 9 array."""
    if isinstance(m, tuple | list) and len(m) == 2:
        F1, G = (np.asarray(x, dtype=float) for x in m)
        if F1.shape != (3, 6) or G.shape != (3, 3):
            raise ValueError(f"(F1, G) must be 3 x 6 and 3 x 3, got {F1.shape} and {G.shape}")
        return np.hstack([F1, G])
    a = np.asarray(m, dtype=float)
    if a.shape != (3, 9):
        raise ValueError(f"[F1 G] must be 3 x 9 (or an (F1, G) pair), got shape {a.shape}")
    return a


def relative_change(prev, new) -> float:
    """Algorithm 1's stopping criterion.

    Parameters
    ----------
    prev, new : (F1, G) pair or array_like (3, 9)
        [F1 G](i) and [F1 G](i+1).

    Returns
    -------
    float
        ‖[F1 G](i+1) − [F1 G](i)‖_F / ‖[F1 G](i+1)‖_F.

    Raises
    ------
    ValueError
        On wrong shapes, or when [F1 G](i+1) is zero.
    """
    a, b = stack_fg(prev), stack_fg(new)
    nb = float(np.linalg.norm(b))
    if nb == 0.0:
        raise ValueError("relative_change: the new [F1 G] is zero, the change is undefined")
    return float(np.linalg.norm(b - a)) / nb


def check_G(G, iteration: int) -> float:
    """Refuse a G the MFISMC cannot invert reliably, before it is flown.

    Parameters
    ----------
    G : array_like, shape (3, 3)
    iteration : int
        The experiment that would fly it (for the message).

    Returns
    -------
    float
        The condition number of G.

    Raises
    ------
    IdentificationError
        When G is not finite or its condition number exceeds :data:`COND_MAX`.
    """
    G = np.asarray(G, dtype=float)
    if not np.isfinite(G).all():
        raise IdentificationError(
            f"iteration {iteration}: G from iteration {iteration - 1} is not finite; "
            "refusing to fly it", iteration)
    cond = float(np.linalg.cond(G))
    if not cond <= COND_MAX:
        raise IdentificationError(
            f"iteration {iteration}: G from iteration {iteration - 1} has condition number "
            f"{cond:.3g} > {COND_MAX:g} (rank G must be 3); refusing to fly it", iteration)
    return cond


def physics_check(G, J=PAPER_J) -> dict:
    """Compare G with diag(1/Jx, 1/Jy, 1/Jz).

    Parameters
    ----------
    G : array_like, shape (3, 3)
    J : sequence of 3 floats
        Jx, Jy, Jz in kg m^2.

    Returns
    -------
    dict
        ``reference_diag`` (1/J), ``diag``, ``diag_rel_error`` (G_ii·J_i − 1, per axis),
        ``max_abs_diag_rel_error``, ``offdiag_rel`` (|G_ij| / |G_ii| for i ≠ j, 3 x 3
        with zero diagonal) and ``max_offdiag_rel``.
    """
    G = np.asarray(G, dtype=float)
    ref = 1.0 / np.asarray(J, dtype=float)
    d = np.diag(G)
    rel = d / ref - 1.0
    off = np.abs(G) / np.abs(d)[:, None]
    np.fill_diagonal(off, 0.0)
    return {
        "reference_diag": ref.tolist(),
        "diag": d.tolist(),
        "diag_rel_error": rel.tolist(),
        "max_abs_diag_rel_error": float(np.max(np.abs(rel))),
        "offdiag_rel": off.tolist(),
        "max_offdiag_rel": float(np.max(off)),
    }
