"""The constants of SARSA tuning and its learning options (:class:`SarsaOptions`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

from orchestrator.study.common import REPO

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
TUNED_PATH = REPO / "src" / "controller_fmu" / "data" / "mfismc_tuned.json"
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
    """Learning settings (every field has a documented default).

    Attributes
    ----------
    episodes : int
        Episodes (flights) per agent, the original flight not counted (default 180).
    agents : int
        Independently seeded agents run at once (default 2, one per core).
    seed : int
        Agent i uses seed ``seed + i`` (default 2024).
    alpha : float
        Learning rate α (default 0.3).
    gamma : float
        Discount γ (default 0.9).
    epsilon : float
        Initial exploration probability ε (default 0.3).
    epsilon_decay : float
        ε is multiplied by this after every episode (default 0.985) ...
    epsilon_min : float
        ... down to this floor (default 0.05).
    k1_floor, tau_floor : float
        k1 and τ are kept ≥ these after every action (default 0.1 each; the FMU
        refuses τ ≤ 0).
    actions_k1, actions_tau : tuple of float
        The paper's Δk1 and Δτ sets; the 15 actions are their product, Δk1 major.
    thresholds : tuple of (str, tuple of float)
        Bin thresholds per error name (degrees, degrees/s), ascending.
    """

    episodes: int = 180
    agents: int = 2
    seed: int = 2024
    alpha: float = 0.3
    gamma: float = 0.9
    epsilon: float = 0.3
    epsilon_decay: float = 0.985
    epsilon_min: float = 0.05
    k1_floor: float = 0.1
    tau_floor: float = 0.1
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
