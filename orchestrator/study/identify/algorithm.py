"""Algorithm 1: model-free identification of the MFISMC's F1 and G (SPEC §5).

The paper's approximate attitude model is ẋ4 = F1·x_l + G·u with
x_l = [φ, θ, ψ, p, q, r]. Algorithm 1 is an outer loop of whole experiments:

* experiment 0 flies with a stabilising controller (the attitude PID), since the
  paper's random F(0), G(0) in [0, 1] would command torques about 100× too large;
* from experiment i's record, ẋ4 is regressed on z = [x_l, M_applied] by least
  squares, Θ = lstsq(Z, Ẋ) = [F1 G]ᵀ;
* experiment i + 1 flies the AttitudeMFISMC with the F1, G of experiment i;
* the loop stops when ‖[F1 G](i+1) − [F1 G](i)‖_F / ‖[F1 G](i+1)‖_F ≤ ε, or after
  ``max_iter`` MFISMC experiments.

Sample alignment (SPEC §7). Row k of the master's record holds the states at t_k
(``plant.phi_m`` …, ``plant.p_m`` …) and the interval outputs of step k
(``plant.Mx_act`` …, ``plant.saturated``), i.e. the torque the plant actually
applied over [t_k, t_{k+1}). The regression pairs row k's x_l and applied torque
with the forward difference (r_{k+1} − r_k)/h of the measured rates: with the torque
held over the step, that difference is the step's mean ẋ4, so the sign term's
switching every step does not smear two inputs into one sample (a central difference
does, SPEC §5). Rows whose ``saturated`` flag is 1 (a rotor clipped: the applied
torque is not the commanded one, and the allocation is nonlinear) are dropped, and
the last row (NaN interval columns) has no forward difference.

Numbering: experiment 0 is the initial (PID) experiment; iteration i ≥ 1 is the i-th
MFISMC experiment, flown with experiment i − 1's estimate. Experiment i's own
regression is [F1 G](i), and the change reported for iteration i compares it with
[F1 G](i − 1).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write
from orchestrator.study.common import FMU_DIR, PAPER_ASSEMBLY, REPO, Flight, log
from orchestrator.study.metrics import DEFAULT_ROLES, Roles

__all__ = [
    "COND_MAX",
    "IdentificationError",
    "IdentifyOptions",
    "IdentifyResult",
    "Iteration",
    "PAPER_J",
    "Samples",
    "check_G",
    "cmd_identify",
    "command_line",
    "defaults_text",
    "experiment_flight",
    "identify",
    "least_squares",
    "physics_check",
    "plot_iterations",
    "regressors",
    "register",
    "relative_change",
    "report_md",
    "source_line",
    "summary",
    "update_defaults",
    "write_outputs",
    "write_partial",
]

#: measured state x_l = [phi theta psi p q r] (plant outputs)
STATE_COLUMNS = ("phi_m", "theta_m", "psi_m", "p_m", "q_m", "r_m")
#: measured rates x4, differenced for ẋ4
RATE_COLUMNS = ("p_m", "q_m", "r_m")
#: torque the plant applied over [t_k, t_{k+1}) (after rotor clipping)
TORQUE_COLUMNS = ("Mx_act", "My_act", "Mz_act")
SATURATED_COLUMN = "saturated"

#: G with a condition number above this is refused (as the AttitudeMFISMC FMU does)
COND_MAX = 1e6
#: the paper's Table 1 inertias Jx, Jy, Jz (kg m^2); G should approach diag(1/J)
PAPER_J = (1.745e-2, 1.745e-2, 3.175e-2)
#: std of the measured-attitude noise of the paper's Fig. 7 (variance 2.5e-5 rad^2)
PAPER_NOISE_STD = 0.005

DEFAULTS_RELATIVE = Path("src") / "controller_fmu" / "data" / "mfismc_defaults.json"
DEFAULTS_FILE = REPO / DEFAULTS_RELATIVE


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


# -- the regression (pure) ---------------------------------------------------------------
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
    """Build Z and Ẋ from a master record, row timing per SPEC §7.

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


def _stack(m) -> np.ndarray:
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
    a, b = _stack(prev), _stack(new)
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


# -- the loop ----------------------------------------------------------------------------
@dataclass(frozen=True)
class IdentifyOptions:
    """Options of Algorithm 1.

    Attributes
    ----------
    t1 : float
        Length T1 of each experiment, s (a multiple of the assembly's step).
    eps : float
        Stop when the relative change of [F1 G] is ≤ eps.
    max_iter : int
        At most this many MFISMC experiments after experiment 0.
    noise : bool
        Measurement noise on: the plant's ``noise_std`` and ``noise_std_rate`` are set
        to :attr:`noise_std` and :attr:`noise_std_rate`, with ``seed`` = :attr:`seed`
        + experiment number.
    noise_std, noise_std_rate : float
        Noise standard deviations (rad, rad/s) used when :attr:`noise` is on; the
        default is the paper's Fig. 7 attitude noise, rate noise off.
    seed : int
        Base seed of the plant's noise generator.
    assembly : str
        The scenario: an assembly file (the paper's circle by default).
    params : tuple of (str, value) pairs
        Extra ``("component.parameter", value)`` overrides for every experiment.
    fmu_dir : str or None
        Folder of the FMUs (None: the assembly's, i.e. ``fmus/``).
    roles : Roles
        Component names in the assembly.

    Raises
    ------
    ValueError
        Naming the option, its value and the rule.
    """

    t1: float = 20.0
    eps: float = 1e-2
    max_iter: int = 8
    noise: bool = False
    noise_std: float = PAPER_NOISE_STD
    noise_std_rate: float = 0.0
    seed: int = 1
    assembly: str = str(PAPER_ASSEMBLY)
    params: tuple = ()
    fmu_dir: str | None = None
    roles: Roles = DEFAULT_ROLES

    def __post_init__(self):
        def bad(name, rule):
            return ValueError(f"option {name}={getattr(self, name)!r} is invalid: {rule}")

        for name in ("t1", "eps", "noise_std", "noise_std_rate"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise bad(name, "it must be a finite number")
            object.__setattr__(self, name, float(v))
        if self.t1 <= 0:
            raise bad("t1", "it must be > 0 s")
        if self.eps <= 0:
            raise bad("eps", "it must be > 0")
        if self.noise_std < 0 or self.noise_std_rate < 0:
            raise bad("noise_std" if self.noise_std < 0 else "noise_std_rate", "it must be >= 0")
        for name, lo in (("max_iter", 1), ("seed", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise bad(name, f"it must be an integer >= {lo}")
            object.__setattr__(self, name, int(v))
        if not isinstance(self.noise, bool):
            raise bad("noise", "it must be True or False")
        object.__setattr__(self, "assembly", str(self.assembly))
        if self.fmu_dir is not None:
            object.__setattr__(self, "fmu_dir", str(self.fmu_dir))
        if isinstance(self.params, Mapping):
            object.__setattr__(self, "params", tuple(self.params.items()))
        try:
            pairs = tuple((str(k), v) for k, v in self.params)
        except (TypeError, ValueError):
            raise bad("params", "it must be a sequence of ('component.parameter', value) "
                      "pairs") from None
        object.__setattr__(self, "params", pairs)
        if not isinstance(self.roles, Roles):
            raise bad("roles", "it must be an orchestrator.study.metrics.Roles")

    def inertia(self) -> tuple[float, float, float]:
        """Jx, Jy, Jz of the scenario: :data:`PAPER_J` unless overridden in ``params``."""
        over = dict(self.params)
        return tuple(
            float(over.get(f"{self.roles.plant}.J{a}", j))
            for a, j in zip("xyz", PAPER_J, strict=True)
        )


@dataclass(frozen=True)
class Iteration:
    """One experiment of Algorithm 1 and its regression.

    Attributes
    ----------
    index : int
        0 for the PID experiment, i ≥ 1 for the i-th MFISMC experiment.
    controller : str
        ``"pid"`` or ``"mfismc"``.
    F1, G : numpy.ndarray
        This experiment's estimate [F1 G](index), 3 x 6 and 3 x 3.
    change : float or None
        Relative change against [F1 G](index − 1) (None for experiment 0).
    n_samples, n_saturated, n_nonfinite, n_candidates : int
        See :class:`Samples`.
    cond_G : float
        Condition number of this G.
    wall_time_s : float
        Flight and regression time.
    """

    index: int
    controller: str
    F1: np.ndarray
    G: np.ndarray
    change: float | None
    n_samples: int
    n_saturated: int
    n_nonfinite: int
    n_candidates: int
    cond_G: float
    wall_time_s: float

    def to_json(self) -> dict:
        return {
            "iteration": self.index,
            "controller": self.controller,
            "flown_with": "attitude PID" if self.index == 0
            else f"AttitudeMFISMC, F1 and G of iteration {self.index - 1}",
            "F1": self.F1.tolist(),
            "G": self.G.tolist(),
            "relative_change": self.change,
            "n_samples": self.n_samples,
            "n_dropped_saturated": self.n_saturated,
            "n_dropped_nonfinite": self.n_nonfinite,
            "n_candidates": self.n_candidates,
            "cond_G": self.cond_G,
            "wall_time_s": self.wall_time_s,
        }


@dataclass(frozen=True)
class IdentifyResult:
    """Outcome of :func:`identify`.

    Attributes
    ----------
    options : IdentifyOptions
    iterations : tuple of Iteration
        Experiment 0 first.
    converged : bool
        Whether the last change is ≤ eps.
    wall_time_s : float
    started : str
        Local start time, ISO 8601.
    """

    options: IdentifyOptions
    iterations: tuple
    converged: bool
    wall_time_s: float
    started: str = field(default="")

    @property
    def final(self) -> Iteration:
        return self.iterations[-1]

    @property
    def F1(self) -> np.ndarray:
        return self.final.F1

    @property
    def G(self) -> np.ndarray:
        return self.final.G

    @property
    def n_iterations(self) -> int:
        """MFISMC iterations flown (experiment 0 not counted)."""
        return len(self.iterations) - 1


def _params_for(options: IdentifyOptions, index: int, F1=None, G=None) -> dict:
    params = dict(options.params)
    pl, att = options.roles.plant, options.roles.attitude
    if options.noise:
        params[f"{pl}.noise_std"] = options.noise_std
        params[f"{pl}.noise_std_rate"] = options.noise_std_rate
        params[f"{pl}.seed"] = options.seed + index
    else:
        params.setdefault(f"{pl}.noise_std", 0.0)
        params.setdefault(f"{pl}.noise_std_rate", 0.0)
    if F1 is not None:
        params[f"{att}.F1"] = np.asarray(F1, dtype=float).tolist()
        params[f"{att}.G"] = np.asarray(G, dtype=float).tolist()
    return params


def experiment_flight(options: IdentifyOptions, index: int, F1=None, G=None) -> Flight:
    """The :class:`Flight` of experiment ``index`` (PID for 0, else MFISMC with F1, G)."""
    return Flight(
        assembly=options.assembly,
        attitude="pid" if index == 0 else "mfismc",
        params=_params_for(options, index, F1, G),
        t_end=options.t1,
        fmu_dir=options.fmu_dir,
        record=(f"{options.roles.plant}.*",),
        label=f"identify experiment {index}",
    )


def _fmt_diag(G) -> str:
    return " ".join(f"{x:.4f}" for x in np.diag(G))


def identify(
    options: IdentifyOptions | None = None,
    progress: Callable[[str], None] | None = log,
    fly: Callable[[Flight], np.ndarray] | None = None,
) -> IdentifyResult:
    """Run Algorithm 1 (SPEC §5).

    Parameters
    ----------
    options : IdentifyOptions, optional
        Default: T1 = 20 s on the paper's circle, ε = 1e-2, at most 8 iterations,
        noise off.
    progress : callable, optional
        Receives one line per experiment (default: stderr); None for silence.
    fly : callable, optional
        ``Flight -> record``; default :func:`orchestrator.study.common.fly`
        (one master run in this process). Tests may substitute a model.

    Returns
    -------
    IdentifyResult

    Raises
    ------
    IdentificationError
        When a flight fails, a regression is impossible, or a G would be refused
        (condition number > 1e6); ``.iterations`` holds the experiments completed.
    """
    from orchestrator.cosim import master
    from orchestrator.study import common

    options = IdentifyOptions() if options is None else options
    fly = common.fly if fly is None else fly
    say = progress or (lambda _msg: None)
    started = time.strftime("%Y-%m-%dT%H:%M:%S")
    t_start = time.perf_counter()
    done: list[Iteration] = []
    converged = False
    for index in range(options.max_iter + 1):
        prev = done[-1] if done else None
        if prev is not None:
            try:
                check_G(prev.G, index)
            except IdentificationError as e:
                raise IdentificationError(str(e), index, done) from None
        t0 = time.perf_counter()
        flight = experiment_flight(options, index, *((prev.F1, prev.G) if prev else ()))
        try:
            rec = fly(flight)
        except master.SimulationError as e:
            raise IdentificationError(
                f"iteration {index} ({flight.attitude}"
                f"{'' if prev is None else f' with F1, G of iteration {index - 1}'}): "
                f"the flight failed: {e}", index, done) from e
        try:
            samples = regressors(rec, options.roles)
            F1, G = least_squares(samples.Z, samples.xdot)
        except (KeyError, ValueError) as e:
            raise IdentificationError(
                f"iteration {index}: the regression failed: {e}", index, done) from e
        change = None if prev is None else relative_change((prev.F1, prev.G), (F1, G))
        it = Iteration(
            index=index, controller=flight.attitude, F1=F1, G=G, change=change,
            n_samples=samples.n, n_saturated=samples.n_saturated,
            n_nonfinite=samples.n_nonfinite, n_candidates=samples.n_candidates,
            cond_G=float(np.linalg.cond(G)), wall_time_s=time.perf_counter() - t0,
        )
        done.append(it)
        say(
            f"identify: iteration {index} ({flight.attitude}): change "
            f"{'-' if change is None else f'{change:.3e}'}, G diag {_fmt_diag(G)}, "
            f"{it.n_samples} samples ({it.n_saturated} saturated dropped), "
            f"{it.wall_time_s:.1f} s"
        )
        if change is not None and change <= options.eps:
            converged = True
            break
    return IdentifyResult(options=options, iterations=tuple(done), converged=converged,
                          wall_time_s=time.perf_counter() - t_start, started=started)


# -- outputs -----------------------------------------------------------------------------
def _row_text(row) -> str:
    return "[" + ", ".join(json.dumps(float(x)) for x in row) + "]"


def defaults_text(F1, G, source: str) -> str:
    """JSON text in the layout of ``mfismc_defaults.json`` (one matrix row per line)."""
    F1 = np.asarray(F1, dtype=float)
    G = np.asarray(G, dtype=float)
    if F1.shape != (3, 6) or G.shape != (3, 3):
        raise ValueError(f"F1 and G must be 3 x 6 and 3 x 3, got {F1.shape} and {G.shape}")
    if not (np.isfinite(F1).all() and np.isfinite(G).all()):
        raise ValueError("F1 and G must be finite")

    def mat(m):
        return "[\n" + ",\n".join(f"    {_row_text(r)}" for r in m) + "\n  ]"

    return (
        "{\n"
        f'  "F1": {mat(F1)},\n'
        f'  "G": {mat(G)},\n'
        f'  "source": {json.dumps(source, ensure_ascii=False)}\n'
        "}\n"
    )


def source_line(result: IdentifyResult, command: str) -> str:
    """The ``source`` string of identified.json / mfismc_defaults.json."""
    o = result.options
    last = result.final
    state = (f"converged after {result.n_iterations} iteration(s), relative change "
             f"{last.change:.3g} <= eps {o.eps:g}" if result.converged
             else f"NOT converged after {result.n_iterations} iteration(s) (last relative "
                  f"change {last.change if last.change is None else f'{last.change:.3g}'}, "
                  f"eps {o.eps:g})")
    return (f"identified by Algorithm 1 (`{command}`) on {result.started[:10]}: experiment 0 "
            f"flown by the attitude PID, then AttitudeMFISMC; T1 = {o.t1:g} s on "
            f"{Path(o.assembly).name}, noise {'on' if o.noise else 'off'}; {state}")


def update_defaults(F1, G, source: str, path: str | os.PathLike | None = None) -> Path:
    """Rewrite the shipped MFISMC defaults atomically (the only writer of that file).

    Parameters
    ----------
    F1, G : array_like
        3 x 6 and 3 x 3.
    source : str
        Provenance line.
    path : path, optional
        Default ``src/controller_fmu/data/mfismc_defaults.json``.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    check_G(G, 0)
    path = DEFAULTS_FILE if path is None else Path(path)
    atomic_write(path, defaults_text(F1, G, source))
    return path


def _shipped_defaults() -> dict | None:
    """The shipped F1, G (read after every flight: importing controller_fmu into this
    process would pin the FMUs to this copy of the package, SPEC §10)."""
    try:
        from controller_fmu.laws.mfismc import load_defaults
    except ImportError:  # pragma: no cover - the project is installed editable
        return None
    return load_defaults()


def plot_iterations(result: IdentifyResult, path: Path) -> None:
    """Every element of F1 and G against the iteration (the paper's Fig. 4)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    its = [it.index for it in result.iterations]
    F1 = np.array([it.F1 for it in result.iterations])
    G = np.array([it.G for it in result.iterations])
    cmap = plt.get_cmap("tab20")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, arr, name, (nr, nc) in ((a1, F1, "F1", (3, 6)), (a2, G, "G", (3, 3))):
        for i in range(nr):
            for j in range(nc):
                ax.plot(its, arr[:, i, j], marker="o", ms=3, lw=1,
                        color=cmap((i * nc + j) % 20),
                        ls="-" if i == j or (name == "F1" and j < 3) else "--",
                        label=f"{name}[{i + 1},{j + 1}]")
        ax.set_xlabel("iteration (0: PID experiment)")
        ax.set_title(f"elements of {name}")
        ax.set_xticks(its)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=3 if name == "F1" else 1, loc="best")
    a1.set_ylabel("F1 element [1/s², 1/s]")
    a2.set_ylabel("G element [1/(kg m²)]")
    fig.suptitle("Algorithm 1: identified F1 and G per iteration (cf. the paper's Fig. 4)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _matrix_md(m, fmt="{:.4f}") -> list[str]:
    m = np.asarray(m)
    lines = ["| " + " | ".join(f"col {j + 1}" for j in range(m.shape[1])) + " |",
             "|" + "---|" * m.shape[1]]
    lines += ["| " + " | ".join(fmt.format(x) for x in row) + " |" for row in m]
    return lines


def summary(result: IdentifyResult, defaults: dict | None = None) -> dict:
    """The figures of ``identify.md``: convergence, physics check, distance to defaults."""
    o = result.options
    out = {
        "converged": result.converged,
        "iterations": result.n_iterations,
        "experiments": len(result.iterations),
        "final_change": result.final.change,
        "eps": o.eps,
        "wall_time_s": result.wall_time_s,
        "physics": physics_check(result.G, o.inertia()),
        "J": list(o.inertia()),
    }
    if defaults is not None:
        FG = _stack((result.F1, result.G))
        D = _stack((defaults["F1"], defaults["G"]))
        Gd = np.asarray(defaults["G"], dtype=float)
        out["vs_defaults"] = {
            "rel_frobenius_FG": float(np.linalg.norm(FG - D) / np.linalg.norm(D)),
            "rel_frobenius_G": float(np.linalg.norm(result.G - Gd) / np.linalg.norm(Gd)),
            "max_abs_F1_diff": float(np.max(np.abs(result.F1 - np.asarray(defaults["F1"])))),
            "source": defaults.get("source", ""),
        }
    return out


def report_md(result: IdentifyResult, s: dict, command: str) -> str:
    o = result.options
    ph = s["physics"]
    noise = (f"on (attitude std {o.noise_std:g} rad, rate std {o.noise_std_rate:g} rad/s)"
             if o.noise else "off")
    lines = [
        "# Algorithm 1: identification of the MFISMC's F1 and G",
        "",
        f"Command: `{command}` (started {result.started}, {result.wall_time_s:.1f} s wall).",
        f"Scenario: {Path(o.assembly).name}, T1 = {o.t1:g} s per experiment, noise {noise}, "
        f"ε = {o.eps:g}, at most {o.max_iter} iterations.",
        "",
        "Experiment 0 flies the attitude PID; iteration i flies the AttitudeMFISMC with the "
        "F1, G regressed from experiment i − 1. Each regression pairs row k's measured x_l "
        "and applied torque (`*_act`, held over [t_k, t_{k+1})) with the forward difference "
        "of the measured rates, saturated steps dropped (SPEC §5, §7).",
        "",
        "## Convergence",
        "",
    ]
    if result.converged:
        lines.append(f"**Converged after {s['iterations']} iteration(s)** "
                     f"(relative change {s['final_change']:.3e} ≤ ε = {o.eps:g}).")
    else:
        ch = s["final_change"]
        lines.append(f"**Not converged** after {s['iterations']} iteration(s) (last relative "
                     f"change {'-' if ch is None else f'{ch:.3e}'} > ε = {o.eps:g}).")
    lines += [
        "",
        "| iteration | controller | relative change | samples | dropped (saturated) | "
        "G diag | cond G | wall [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for it in result.iterations:
        ch = "-" if it.change is None else f"{it.change:.3e}"
        lines.append(f"| {it.index} | {it.controller} | {ch} | {it.n_samples} | "
                     f"{it.n_saturated} | {_fmt_diag(it.G)} | {it.cond_G:.3f} | "
                     f"{it.wall_time_s:.1f} |")
    ref = ph["reference_diag"]
    lines += [
        "",
        "![F1 and G per iteration](iterations.png)",
        "",
        "## Final estimate",
        "",
        "G:",
        "",
        *_matrix_md(result.G),
        "",
        "F1 (columns φ θ ψ p q r):",
        "",
        *_matrix_md(result.F1),
        "",
        "## Physics check: G against diag(1/Jx, 1/Jy, 1/Jz)",
        "",
        f"J = {', '.join(f'{j:g}' for j in s['J'])} kg m²; "
        f"1/J = {', '.join(f'{x:.4f}' for x in ref)}.",
        "",
        "| axis | G_ii | 1/J_i | relative error |",
        "|---|---|---|---|",
    ]
    for a, g, r, e in zip("xyz", ph["diag"], ref, ph["diag_rel_error"], strict=True):
        lines.append(f"| {a} | {g:.4f} | {r:.4f} | {100 * e:+.3f} % |")
    lines += [
        "",
        f"Largest relative diagonal error {100 * ph['max_abs_diag_rel_error']:.3f} %; "
        f"largest off-diagonal |G_ij| / |G_ii| {100 * ph['max_offdiag_rel']:.3f} %.",
        "The true F1 is near 0 (f2 is quadratic in the rates); the identified F1 is the "
        "least-squares linearisation of f2 and of what the regressors correlate with along "
        "this flight.",
    ]
    if "vs_defaults" in s:
        v = s["vs_defaults"]
        lines += [
            "",
            "## Against the shipped defaults",
            "",
            f"`{DEFAULTS_RELATIVE.as_posix()}` ({v['source']}):",
            f"relative Frobenius difference ‖[F1 G] − [F1 G]_shipped‖ / ‖[F1 G]_shipped‖ = "
            f"{v['rel_frobenius_FG']:.3e}; G alone {v['rel_frobenius_G']:.3e}; "
            f"largest |ΔF1| element {v['max_abs_F1_diff']:.4f}.",
        ]
    lines.append("")
    return "\n".join(lines)


def write_outputs(result: IdentifyResult, out: str | os.PathLike, command: str) -> dict:
    """Write iterations.json, identified.json, iterations.png and identify.md under ``out``.

    Returns
    -------
    dict
        The summary figures (as in identify.md).
    """
    from orchestrator.study.report import write_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    o = result.options
    s = summary(result, _shipped_defaults())
    write_json({
        "command": command,
        "started": result.started,
        "options": {
            "t1": o.t1, "eps": o.eps, "max_iter": o.max_iter, "noise": o.noise,
            "noise_std": o.noise_std, "noise_std_rate": o.noise_std_rate, "seed": o.seed,
            "assembly": o.assembly, "params": [list(p) for p in o.params],
            "fmu_dir": o.fmu_dir,
        },
        "converged": result.converged,
        "wall_time_s": result.wall_time_s,
        "iterations": [it.to_json() for it in result.iterations],
    }, out / "iterations.json")
    atomic_write(out / "identified.json",
                  defaults_text(result.F1, result.G, source_line(result, command)))
    plot_iterations(result, out / "iterations.png")
    atomic_write(out / "identify.md", report_md(result, s, command))
    write_json(s, out / "summary.json")
    return s


def write_partial(iterations, out: str | os.PathLike, command: str, error: str) -> None:
    """iterations.json of a run that stopped early (with the error)."""
    from orchestrator.study.report import write_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json({"command": command, "error": error, "converged": False,
                "iterations": [it.to_json() for it in iterations]}, out / "iterations.json")


# -- CLI ---------------------------------------------------------------------------------
def command_line(options: IdentifyOptions, update_defaults: bool = False,
                 defaults_file: str | os.PathLike | None = None) -> str:
    """The ``quadfmu identify`` command that reproduces ``options`` (for provenance).

    ``defaults_file`` (the ``--defaults-file`` of ``--update-defaults``) is named only
    when it is not the shipped file.
    """
    import shlex

    d = IdentifyOptions()
    parts = ["quadfmu identify", f"--t1 {options.t1:g}", f"--eps {options.eps:g}",
             f"--max-iter {options.max_iter}"]
    if options.noise:
        parts.append("--noise")
    if Path(options.assembly).resolve() != Path(d.assembly).resolve():
        parts.append(f"--assembly {shlex.quote(options.assembly)}")
    if options.fmu_dir is not None:
        parts.append(f"--fmu-dir {shlex.quote(options.fmu_dir)}")
    if update_defaults:
        parts.append("--update-defaults")
        if defaults_file is not None and Path(defaults_file).resolve() != DEFAULTS_FILE.resolve():
            parts.append(f"--defaults-file {shlex.quote(str(defaults_file))}")
    return " ".join(parts)


def cmd_identify(args) -> int:
    import sys

    from orchestrator.study.verbs import new_out_dir, usage_error

    try:
        options = IdentifyOptions(
            t1=args.t1, eps=args.eps, max_iter=args.max_iter, noise=args.noise,
            assembly=args.assembly, fmu_dir=args.fmu_dir,
        )
    except ValueError as e:
        return usage_error(str(e))
    if args.defaults_file is not None and not args.update_defaults:
        return usage_error("--defaults-file is the file --update-defaults rewrites: "
                    "give --update-defaults too")
    out = Path(args.out) if args.out else new_out_dir(REPO / "results", "identify")
    command = command_line(options, args.update_defaults, args.defaults_file)
    try:
        result = identify(options)
    except IdentificationError as e:
        write_partial(e.iterations, out, command, str(e))
        print(f"wrote {out}/iterations.json ({len(e.iterations)} experiment(s))")
        return usage_error(str(e))
    s = write_outputs(result, out, command)
    ph = s["physics"]
    print(f"wrote {out}/identify.md, identified.json, iterations.json, iterations.png")
    print(f"{'converged' if result.converged else 'NOT converged'} after "
          f"{result.n_iterations} iteration(s), last change {result.final.change:.3e}; "
          f"G diag {_fmt_diag(result.G)} vs 1/J "
          f"{' '.join(f'{x:.4f}' for x in ph['reference_diag'])} "
          f"(max diag error {100 * ph['max_abs_diag_rel_error']:.3f} %, max off-diagonal "
          f"{100 * ph['max_offdiag_rel']:.3f} %); {result.wall_time_s:.1f} s")
    if args.update_defaults:
        if not result.converged:
            target = DEFAULTS_FILE if args.defaults_file is None else Path(args.defaults_file)
            return usage_error(f"--update-defaults: not converged (last relative change "
                        f"{result.final.change:.3e} > eps {options.eps:g}); {target} is "
                        "unchanged")
        path = update_defaults(result.F1, result.G, source_line(result, command),
                               path=args.defaults_file)
        print(f"rewrote {path}")
        if path.resolve() == DEFAULTS_FILE.resolve():
            print("the FMUs embed these defaults: rebuild them (`quadfmu build`) and commit "
                  f"{DEFAULTS_RELATIVE.as_posix()} together with fmus/", file=sys.stderr)
    return 0


def register(subparsers) -> None:
    """Add the ``identify`` verb."""
    p = subparsers.add_parser(
        "identify",
        help="Algorithm 1: identify the MFISMC's F1 and G from flights (SPEC §5)",
        description="Experiment 0 flies the attitude PID; each further experiment flies the "
                    "AttitudeMFISMC with the previous regression's F1, G, until the relative "
                    "change of [F1 G] is <= eps. Writes only under --out unless "
                    "--update-defaults.",
    )
    d = IdentifyOptions()
    p.add_argument("--out", default=None, help="output folder (default: new folder in results/)")
    p.add_argument("--t1", type=float, default=d.t1,
                   help=f"length T1 of each experiment, s (default {d.t1:g})")
    p.add_argument("--eps", type=float, default=d.eps,
                   help=f"stop when the relative change of [F1 G] is <= eps (default {d.eps:g})")
    p.add_argument("--max-iter", type=int, default=d.max_iter,
                   help=f"at most this many MFISMC iterations after the PID experiment "
                        f"(default {d.max_iter})")
    p.add_argument("--noise", action="store_true",
                   help=f"measurement noise on (attitude std {PAPER_NOISE_STD:g} rad, paper "
                        f"Fig. 7)")
    p.add_argument("--assembly", default=d.assembly,
                   help="scenario assembly (default: the paper's circle)")
    p.add_argument("--fmu-dir", default=None,
                   help=f"where to find the FMUs (default: the assembly's, {FMU_DIR.name}/)")
    p.add_argument("--update-defaults", action="store_true",
                   help=f"rewrite {DEFAULTS_RELATIVE.as_posix()} (or --defaults-file) with the "
                        "result, only if the run converged (then rebuild the FMUs and commit)")
    p.add_argument("--defaults-file", default=None, metavar="FILE",
                   help=f"with --update-defaults: the file to rewrite instead of "
                        f"{DEFAULTS_RELATIVE.as_posix()} (e.g. a copy, to try the update "
                        "without touching the tracked file)")
    p.set_defaults(func=cmd_identify)
