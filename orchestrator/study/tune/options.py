"""The constants of SARSA tuning and its options: what is learned (:class:`SarsaOptions`),
what is flown (:class:`TuneSettings`) and how the verb runs (:class:`TuneCommand`).

Every default and every ``--help`` text of ``quadfmu tune`` is a field here
(:func:`orchestrator.study.verbs.option`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path

from orchestrator.resources import controller_data, shown
from orchestrator.study.common import PAPER_ASSEMBLY, PAPER_NOISE_STD
from orchestrator.study.executor import ExecutorOptions
from orchestrator.study.verbs import option

#: channels: (angle, rate) error names; the learner of channel l tunes k1_l and tau_l
CHANNELS = ("phi", "theta", "psi")
RATE_OF = {"phi": "p", "theta": "q", "psi": "r"}
ERRORS = ("phi", "p", "theta", "q", "psi", "r")

#: the paper's state thresholds (§4), read in degrees (angles) and degrees/s (rates)
PAPER_THRESHOLDS = (
    ("phi", (0.0, 0.06, 0.08, 0.1, 0.12, 0.15, 0.18)),
    ("theta", (0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5)),
    ("psi", (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45)),
    ("p", (0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55)),
    ("q", (0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7)),
    ("r", (0.1, 0.15, 0.2, 0.22, 0.28, 0.3, 0.32, 0.35, 0.37, 0.4, 0.42, 0.45, 0.5)),
)
#: the paper's change of E_l + E_j per channel (§4, Fig. 8), percent
PAPER_REDUCTION = {"phi": -92.97, "theta": -78.18, "psi": -0.37}
#: the committed tuned gains that ``quadfmu reproduce`` re-flies
TUNED_PATH = controller_data("mfismc_tuned.json")
#: the paper's attitude gains (§4), used when the FMU's start values cannot be read
PAPER_GAINS = {f"{g}_{c}": 5.0 for g in ("k1", "tau") for c in CHANNELS}


def gain_names() -> tuple[str, ...]:
    """``("k1_phi", "tau_phi", "k1_theta", ...)``: the six tuned parameters."""
    return tuple(f"{g}_{c}" for c in CHANNELS for g in ("k1", "tau"))


# ---------------------------------------------------------------------------------------
# Options
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SarsaOptions:
    """Learning settings; each default is the field's (``quadfmu tune --help`` shows them).

    Attributes
    ----------
    episodes : int
        Episodes (flights) per agent, the original flight not counted.
    agents : int
        Independently seeded agents run at once (one per core).
    seed : int
        Agent i uses seed ``seed + i``.
    alpha : float
        Learning rate α.
    gamma : float
        Discount γ.
    epsilon : float
        Initial exploration probability ε.
    epsilon_decay : float
        ε is multiplied by this after every episode ...
    epsilon_min : float
        ... down to this floor.
    k1_floor, tau_floor : float
        k1 and τ are kept ≥ these after every action (the FMU refuses τ ≤ 0).
    actions_k1, actions_tau : tuple of float
        The paper's Δk1 and Δτ sets; the 15 actions are their product, Δk1 major.
    thresholds : tuple of (str, tuple of float)
        Bin thresholds per error name (degrees, degrees/s), ascending.
    """

    episodes: int = option(180, "episodes per agent (default {default})")
    agents: int = option(2, "independently seeded agents (default {default})")
    seed: int = option(2024, "base seed (default {default})")
    alpha: float = option(0.3, "learning rate (default {default})")
    gamma: float = option(0.9, "discount (default {default})")
    epsilon: float = option(0.3, "initial exploration (default {default})")
    epsilon_decay: float = option(0.985, "factor on epsilon per episode (default {default})")
    epsilon_min: float = option(0.05, "floor of epsilon (default {default})")
    k1_floor: float = option(0.1, "k1 kept >= this (default {default})")
    tau_floor: float = option(0.1, "tau kept >= this (default {default})")
    actions_k1: tuple = (-3.0, -1.0, 0.0, 1.0, 3.0)
    actions_tau: tuple = (-0.2, 0.0, 0.2)
    thresholds: tuple = PAPER_THRESHOLDS

    def __post_init__(self):
        object.__setattr__(self, "actions_k1", tuple(float(x) for x in self.actions_k1))
        object.__setattr__(self, "actions_tau", tuple(float(x) for x in self.actions_tau))
        thr = dict(PAPER_THRESHOLDS)
        thr.update({str(k): v for k, v in dict(self.thresholds).items()})
        unknown = set(thr) - set(ERRORS)
        if unknown:
            raise ValueError(f"thresholds for unknown errors {sorted(unknown)}; use {ERRORS}")
        norm = []
        for name in ERRORS:
            t = tuple(float(x) for x in thr[name])
            ascending = all(b >= a for a, b in zip(t[:-1], t[1:], strict=True))
            if not t or not ascending or not all(map(math.isfinite, t)):
                raise ValueError(f"thresholds of {name} must be finite and ascending, got {t}")
            norm.append((name, t))
        object.__setattr__(self, "thresholds", tuple(norm))
        if self.episodes < 0 or self.agents < 1:
            raise ValueError("episodes must be >= 0 and agents >= 1")
        if not (0 < self.alpha <= 1 and 0 <= self.gamma <= 1):
            raise ValueError("alpha must be in (0, 1] and gamma in [0, 1]")
        if not (0 <= self.epsilon_min <= 1 and 0 <= self.epsilon <= 1
                and 0 < self.epsilon_decay <= 1):
            raise ValueError("epsilon, epsilon_min must be in [0, 1], epsilon_decay in (0, 1]")
        if self.k1_floor < 0 or self.tau_floor <= 0:
            raise ValueError("k1_floor must be >= 0 and tau_floor > 0")

    @property
    def actions(self) -> tuple[tuple[float, float], ...]:
        """The (Δk1, Δτ) pairs, index a = i_k1 * len(actions_tau) + i_tau."""
        return tuple((dk, dt) for dk in self.actions_k1 for dt in self.actions_tau)

    def threshold(self, name: str) -> tuple[float, ...]:
        """Thresholds of one error (``"phi"`` ... ``"r"``)."""
        return dict(self.thresholds)[name]

    def q_shape(self, channel: str) -> tuple[int, int, int]:
        """(angle bins, rate bins, actions) of a channel's Q-table."""
        return (len(self.threshold(channel)) + 1, len(self.threshold(RATE_OF[channel])) + 1,
                len(self.actions))

    def to_json(self) -> dict:
        d = asdict(self)
        d["thresholds"] = {k: list(v) for k, v in self.thresholds}
        d["actions_k1"], d["actions_tau"] = list(self.actions_k1), list(self.actions_tau)
        return d

    @classmethod
    def from_json(cls, d: Mapping) -> SarsaOptions:
        d = dict(d)
        if "thresholds" in d:
            d["thresholds"] = tuple((k, tuple(v)) for k, v in dict(d["thresholds"]).items())
        return cls(**d)


@dataclass(frozen=True)
class TuneSettings:
    """What every flight of a tuning run flies (``config.json``'s ``settings``).

    Attributes
    ----------
    assembly : str
        The assembly file (made absolute).
    fmu_dir : str or None
        Folder of the FMUs (made absolute; None: the assembly's).
    t1 : float
        Episode length T1, s.
    params : tuple of (str, value) pairs
        Base overrides ``("component.parameter", value)`` for every flight (a Mapping is
        accepted).
    learn_noise : bool
        Learn with measurement noise on.
    noise_std, noise_std_rate : float
        The plant's noise for noisy flights (rad, rad/s).
    refly : int
        Noise-on re-flights of the original and the tuned sets.
    """

    assembly: str = option(str(PAPER_ASSEMBLY), "assembly file")
    fmu_dir: str | None = option(None, "FMU folder (default: the assembly's)")
    t1: float = option(20.0, "episode length T1, s (default {default})")
    params: tuple = option((), "base parameter override for every flight (repeatable)",
                           flag="--set", action="append", metavar="COMP.VAR=VALUE")
    learn_noise: bool = option(False, "learn with measurement noise on", flag="--noise")
    noise_std: float = option(PAPER_NOISE_STD,
                              "plant noise_std for noisy flights, rad (default {default})")
    noise_std_rate: float = option(
        0.0, "plant noise_std_rate for noisy flights, rad/s (default {default})")
    refly: int = option(5, "noise-on re-flights of the original and tuned sets "
                           "(default {default})")

    def __post_init__(self):
        object.__setattr__(self, "assembly", str(Path(self.assembly).resolve()))
        object.__setattr__(self, "fmu_dir",
                           str(Path(self.fmu_dir).resolve()) if self.fmu_dir else None)
        params = self.params.items() if isinstance(self.params, Mapping) else self.params
        object.__setattr__(self, "params", tuple((str(k), v) for k, v in params))
        for name, kind in (("t1", float), ("learn_noise", bool), ("noise_std", float),
                           ("noise_std_rate", float), ("refly", int)):
            object.__setattr__(self, name, kind(getattr(self, name)))

    def to_json(self) -> dict:
        """The settings as ``config.json`` and :func:`orchestrator.study.tune.run.run`
        take them (``params`` a dict)."""
        return {**asdict(self), "params": dict(self.params)}


@dataclass(frozen=True)
class TuneCommand:
    """How ``quadfmu tune`` runs (nothing here changes a result).

    Attributes
    ----------
    thresholds_file : str or None
        JSON file ``{error: [thresholds]}`` overriding :data:`PAPER_THRESHOLDS`.
    workers : int or None
        Processes of the :class:`~orchestrator.study.executor.Executor` (None: one per
        agent, at most the CPU count; 1: in this process).
    scheduler : str or None
        Address of a running Dask scheduler to run the agents and re-flights on instead.
    out : str or None
        Run folder (None: a new folder under ``results/``).
    resume, refly_only, update_defaults : bool
        See the flags' help.
    """

    thresholds_file: str | None = option(
        None, "JSON file {error: [thresholds]} overriding the paper's (deg, deg/s)",
        flag="--thresholds", metavar="THRESHOLDS")
    workers: int | None = option(
        None, "processes (default: one per agent, at most the CPU count; 1: in this "
              "process)", type=int, metavar="N")
    scheduler: str | None = option(
        None, "run the agents and re-flights on a running Dask scheduler (tcp://HOST:PORT, "
              "tls://...); its workers must see --out and the FMUs at the same paths",
        metavar="ADDRESS")
    out: str | None = option(None, "run folder (default: new folder in results/)")
    resume: bool = option(False, "continue the run in --out")
    refly_only: bool = option(
        False, "learn nothing: re-fly the original and the committed tuned gains (noise off, "
               "then noise on) and report them like a tuning run")
    update_defaults: bool = option(
        False, f"also write {shown(TUNED_PATH)} (the copy "
               "`quadfmu reproduce` re-flies)")

    def __post_init__(self):
        ExecutorOptions(workers=self.workers, scheduler=self.scheduler)  # checks both
