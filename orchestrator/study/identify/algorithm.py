"""Algorithm 1's loop of experiments: fly, regress, fly with the estimate, until the
relative change of [F1 G] is at most ε."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from orchestrator.study.common import Flight, log
from orchestrator.study.executor import Executor
from orchestrator.study.identify.options import IdentifyOptions
from orchestrator.study.identify.regression import (
    IdentificationError,
    check_G,
    least_squares,
    regressors,
    relative_change,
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


def fmt_diag(G) -> str:
    """The diagonal of G, as the progress lines and the report write it."""
    return " ".join(f"{x:.4f}" for x in np.diag(G))


def _fly_job(flight: Flight, stop=None):
    """One experiment's flight on a worker: its record, or the failure's message (a
    SimulationError does not survive pickling); ``stop``: the caller's, in-process."""
    from orchestrator.cosim import master
    from orchestrator.study import common

    try:
        return common.fly(flight, stop=stop)
    except master.SimulationError as e:
        return str(e)


def _flier(ex: Executor) -> Callable[[Flight], np.ndarray]:
    """``Flight -> record`` on ``ex``; a failed flight raises SimulationError here."""
    from orchestrator.cosim import master

    def fly(flight: Flight) -> np.ndarray:
        rec = ex.map(_fly_job, [flight])[0]
        if isinstance(rec, str):
            raise master.SimulationError(rec, result=None)
        return rec

    return fly


def _experiment(options: IdentifyOptions, index: int, done: list,
                fly: Callable[[Flight], np.ndarray]) -> Iteration:
    """Fly experiment ``index`` with the estimate of the one before, and regress.

    Raises
    ------
    IdentificationError
        When the previous G would be refused, the flight fails or the regression does.
    """
    from orchestrator.cosim import master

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
    return Iteration(
        index=index, controller=flight.attitude, F1=F1, G=G,
        change=None if prev is None else relative_change((prev.F1, prev.G), (F1, G)),
        n_samples=samples.n, n_saturated=samples.n_saturated,
        n_nonfinite=samples.n_nonfinite, n_candidates=samples.n_candidates,
        cond_G=float(np.linalg.cond(G)), wall_time_s=time.perf_counter() - t0,
    )


def _loop(options: IdentifyOptions, say: Callable[[str], None],
          fly: Callable[[Flight], np.ndarray]) -> IdentifyResult:
    """Experiments 0, 1, ... until the change is at most ε or ``max_iter`` is reached."""
    started = time.strftime("%Y-%m-%dT%H:%M:%S")
    t_start = time.perf_counter()
    done: list[Iteration] = []
    converged = False
    for index in range(options.max_iter + 1):
        it = _experiment(options, index, done, fly)
        done.append(it)
        say(
            f"identify: iteration {index} ({it.controller}): change "
            f"{'-' if it.change is None else f'{it.change:.3e}'}, G diag {fmt_diag(it.G)}, "
            f"{it.n_samples} samples ({it.n_saturated} saturated dropped), "
            f"{it.wall_time_s:.1f} s"
        )
        if it.change is not None and it.change <= options.eps:
            converged = True
            break
    return IdentifyResult(options=options, iterations=tuple(done), converged=converged,
                          wall_time_s=time.perf_counter() - t_start, started=started)


def identify(
    options: IdentifyOptions | None = None,
    progress: Callable[[str], None] | None = log,
    fly: Callable[[Flight], np.ndarray] | None = None,
    stop=None,
) -> IdentifyResult:
    """Run Algorithm 1 (docs/experiments.md, Identification).

    Parameters
    ----------
    options : IdentifyOptions, optional
        Default ``IdentifyOptions()`` (the paper's circle, noise off).
    progress : callable, optional
        Receives one line per experiment (default: stderr); None for silence.
    fly : callable, optional
        ``Flight -> record``; default: :func:`orchestrator.study.common.fly` on an
        :class:`~orchestrator.study.executor.Executor` of ``options.workers`` processes
        (1: in this process) or on ``options.scheduler``. Tests may substitute a model.

    Returns
    -------
    IdentifyResult

    Raises
    ------
    IdentificationError
        When a flight fails, a regression is impossible, or a G would be refused
        (condition number > 1e6); ``.iterations`` holds the experiments completed.

    ``stop`` (the caller's stop object) is read by every flight in this process.
    """
    options = IdentifyOptions() if options is None else options
    say = progress or (lambda _msg: None)
    if fly is not None:
        return _loop(options, say, fly)
    with Executor(workers=options.workers, scheduler=options.scheduler, stop=stop) as ex:
        return _loop(options, say, _flier(ex))
