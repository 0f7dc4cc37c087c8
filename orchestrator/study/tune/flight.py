"""The real environment of SARSA: fly the assembly with a parameter set, return the MAEs."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from orchestrator.study.common import Flight, build_assembly, fly, log
from orchestrator.study.tune.learn import run_agent
from orchestrator.study.tune.options import (
    CHANNELS,
    ERRORS,
    PAPER_GAINS,
    SarsaOptions,
    TuneSettings,
    gain_names,
)
from orchestrator.study.tune.state import Baseline, channel_sums


def _roles(assembly):
    from orchestrator.study.metrics import Roles

    names = {}
    for role in ("trajectory", "position", "attitude", "plant"):
        comps = assembly.by_role(role)
        names[role] = comps[0].name if comps else role
    return Roles(**names)


def mae_degrees(rec, roles=None) -> dict[str, float]:
    """Mean absolute angle and rate errors of a record (degrees, degrees/s).

    Errors against the raw set-points (:func:`orchestrator.study.metrics.attitude_errors`),
    averaged over every row of the record (0 ≤ t ≤ T1), i.e. E_i = (1/T1)∫|e_i|dt on
    the uniform grid.
    """
    from orchestrator.study.metrics import DEFAULT_ROLES, attitude_errors

    err = attitude_errors(rec, roles or DEFAULT_ROLES)
    return {k: float(np.degrees(np.nanmean(np.abs(err[k])))) for k in ERRORS}


@dataclass(frozen=True)
class FlightEnv:
    """The real environment: fly the assembly with a parameter set, return the MAEs.

    Attributes
    ----------
    flight : Flight
        Assembly, T1 and base overrides (``params``: e.g. identified F1, G; noise off).
    roles : Roles
        Component names of the four roles (for the metrics and the overrides).
    noise : bool
        Learn with measurement noise on (a fresh plant seed per episode).
    noise_std, noise_std_rate : float
        Noise levels when ``noise`` is set.
    stop : StopFlag or None
        The caller's stop object, read by each flight (set in the caller's process only,
        :meth:`with_stop`; never pickled to a worker).
    """

    flight: Flight
    roles: object = None
    noise: bool = False
    noise_std: float = TuneSettings.noise_std
    noise_std_rate: float = TuneSettings.noise_std_rate
    stop: object = field(default=None, compare=False, repr=False)

    def with_stop(self, stop) -> FlightEnv:
        """This environment with its flights reading ``stop`` (itself when None)."""
        return self if stop is None else replace(self, stop=stop)

    def __getstate__(self):  # a stop object stays in its process
        return {**self.__dict__, "stop": None}

    def __setstate__(self, state):
        self.__dict__.update(state)

    @property
    def attitude(self) -> str:
        return self.roles.attitude if self.roles else "attitude"

    @property
    def plant(self) -> str:
        return self.roles.plant if self.roles else "plant"

    def params(self, gains: Mapping, seed: int | None = None, noise: bool | None = None) -> dict:
        """The flight's overrides for a parameter set (noise as learned unless given)."""
        noise = self.noise if noise is None else noise
        p = dict(self.flight.params)
        p.update({f"{self.attitude}.{k}": float(v) for k, v in gains.items()})
        p[f"{self.plant}.noise_std"] = self.noise_std if noise else 0.0
        p[f"{self.plant}.noise_std_rate"] = self.noise_std_rate if noise else 0.0
        if noise and seed is not None:
            p[f"{self.plant}.seed"] = int(seed)
        return p

    def fly(self, gains: Mapping, seed: int | None = None, noise: bool | None = None):
        """MAEs (degrees, degrees/s) of one flight, or a str naming the failure."""
        from orchestrator.cosim.master import SimulationError

        f = replace(self.flight, params=self.params(gains, seed, noise))
        try:
            rec = fly(f, stop=self.stop)
        except SimulationError as e:
            return f"simulation failed: {e}"
        mae = mae_degrees(rec, self.roles)
        if not all(math.isfinite(v) for v in mae.values()):
            return "non-finite errors"
        return mae

    def __call__(self, gains: Mapping, seed: int):
        return self.fly(gains, seed)


@dataclass(frozen=True)
class AgentJob:
    """What a worker process needs to run one agent (picklable)."""

    out: str
    options: SarsaOptions
    baseline: Baseline
    index: int
    env: FlightEnv


def agent_job(job: AgentJob, stop=None) -> int:
    """One agent's episodes (a task of the executor; ``stop``: the caller's, in-process)."""
    st = run_agent(Path(job.out), job.options, job.baseline, job.index,
                   job.env.with_stop(stop), progress=log)
    return st.episode


def learning_flight_job(item, stop=None) -> dict | str:
    """One flight, noise as learned: ``(env, gains, seed)`` -> MAEs or the failure."""
    env, gains, seed = item
    return env.with_stop(stop)(gains, seed)


def refly_job(item, stop=None) -> dict | str:
    """One re-flight with noise on: ``(env, gains, seed)`` -> MAEs or the failure."""
    env, gains, seed = item
    return env.with_stop(stop).fly(gains, seed=seed, noise=True)


def original_gains(flight: Flight, attitude: str) -> dict[str, float]:
    """k1 and τ the attitude component flies with: override, else assembly, else FMU start."""
    from orchestrator.cosim.description.model import fmu_info

    a = build_assembly(flight)
    comp = a.component(attitude)
    try:
        info = fmu_info(a.fmu_path(attitude))
        starts = {k: info.variables[k].start for k in gain_names() if k in info.variables}
    except Exception:  # fall back to the paper's gains
        starts = {}
    out = {}
    for k in gain_names():
        v = flight.params.get(f"{attitude}.{k}", comp.parameters.get(k, starts.get(k)))
        out[k] = float(PAPER_GAINS[k] if v is None else v)
    return out


def refly_seeds(seed: int, n: int) -> list[int]:
    """Fresh plant seeds for the noise-on re-flights (never used in learning)."""
    ss = np.random.SeedSequence([int(seed), 0x5A45])
    return [int(x % (2**31 - 1)) for x in ss.generate_state(n)]


def summarise_spread(runs: Sequence) -> dict:
    """Mean, sd, min, max per error and per channel sum over the successful re-flights."""
    ok = [r for r in runs if not isinstance(r, str)]
    out = {"n": len(runs), "failed": len(runs) - len(ok)}
    if not ok:
        return out
    for k in (*ERRORS, *(f"S_{c}" for c in CHANNELS)):
        if k.startswith("S_"):
            vals = np.array([channel_sums(r)[k[2:]] for r in ok])
        else:
            vals = np.array([r[k] for r in ok])
        out[k] = {"mean": float(vals.mean()), "sd": float(vals.std(ddof=1)) if vals.size > 1
                  else 0.0, "min": float(vals.min()), "max": float(vals.max())}
    return out


def reduction(before: float, after: float) -> float:
    """Change in percent, (after − before) / before · 100."""
    return float("nan") if before == 0 else 100.0 * (after - before) / before


def make_env(settings: Mapping) -> FlightEnv:
    """The FlightEnv a run's settings describe."""
    f = Flight(assembly=settings["assembly"], fmu_dir=settings["fmu_dir"],
               t_end=settings["t1"], params=dict(settings["params"]), label="tune")
    roles = _roles(build_assembly(f))
    return FlightEnv(flight=f, roles=roles, noise=settings["learn_noise"],
                     noise_std=settings["noise_std"], noise_std_rate=settings["noise_std_rate"])
