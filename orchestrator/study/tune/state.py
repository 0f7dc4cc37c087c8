"""One agent's state, the original parameters, and the files they are kept in.

After every episode an agent's complete state (Q-tables, generator states,
parameters, pending actions, ε, episode log) is written atomically to
``agents/agent-NN.json`` and its best qualifying set to ``agents/agent-NN-best.json``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write_json
from orchestrator.study.tune.options import CHANNELS, RATE_OF


def channel_sums(mae: Mapping[str, float]) -> dict[str, float]:
    """S_l = E_l + E_j per channel."""
    return {c: float(mae[c] + mae[RATE_OF[c]]) for c in CHANNELS}


def total(s: Mapping[str, float]) -> float:
    """Σ_c S_c over the three channels (degrees + degrees/s)."""
    return float(sum(s[c] for c in CHANNELS))


def channel_rng(agent_seed: int, channel_index: int) -> np.random.Generator:
    """The generator of one channel learner: ``default_rng([agent_seed, channel])``."""
    return np.random.default_rng([int(agent_seed), int(channel_index)])


@dataclass
class AgentState:
    """Everything one agent needs to continue (mutable; written after every episode).

    Attributes
    ----------
    index, seed : int
        Agent number and its seed.
    episode : int
        Episodes completed (0 = only the original flown).
    epsilon : float
        ε for the next action choice.
    gains : dict
        The current parameter set (last one that flew), ``{"k1_phi": ...}``.
    state : dict
        Per channel, the bins (angle, rate) of the current set.
    action : dict
        Per channel, the action already chosen for the next episode (SARSA's a).
    q : dict
        Per channel, the Q-table (numpy array, see :meth:`SarsaOptions.q_shape`).
    rng : dict
        Per channel, its ``numpy.random.Generator``.
    log : list of dict
        One entry per episode (see :func:`agent_step`).
    best : dict
        The best qualifying set so far, ``{"episode", "gains", "S", "mae", "total"}``.
    """

    index: int
    seed: int
    episode: int
    epsilon: float
    gains: dict
    state: dict
    action: dict
    q: dict
    rng: dict
    log: list = field(default_factory=list)
    best: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return {
            "index": self.index, "seed": self.seed, "episode": self.episode,
            "epsilon": self.epsilon, "gains": dict(self.gains),
            "state": {c: list(s) for c, s in self.state.items()},
            "action": dict(self.action),
            "q": {c: q.tolist() for c, q in self.q.items()},
            "rng": {c: g.bit_generator.state for c, g in self.rng.items()},
            "log": self.log, "best": self.best,
        }

    @classmethod
    def from_json(cls, d: Mapping) -> AgentState:
        rngs = {}
        for c, st in d["rng"].items():
            bg = getattr(np.random, st["bit_generator"])()
            bg.state = st
            rngs[c] = np.random.Generator(bg)
        return cls(
            index=int(d["index"]), seed=int(d["seed"]), episode=int(d["episode"]),
            epsilon=float(d["epsilon"]), gains={k: float(v) for k, v in d["gains"].items()},
            state={c: tuple(int(x) for x in s) for c, s in d["state"].items()},
            action={c: int(a) for c, a in d["action"].items()},
            q={c: np.asarray(q, dtype=float) for c, q in d["q"].items()},
            rng=rngs, log=list(d["log"]), best=dict(d["best"]),
        )


@dataclass(frozen=True)
class Baseline:
    """The original parameters and their (noise-off) MAEs in degrees and degrees/s."""

    gains: Mapping
    mae: Mapping

    @property
    def S(self) -> dict[str, float]:
        """S_l = E_l + E_j per channel (the paper's symbol)."""
        return channel_sums(self.mae)

    def to_json(self) -> dict:
        return {"gains": dict(self.gains), "mae": dict(self.mae), "S": self.S}

    @classmethod
    def from_json(cls, d: Mapping) -> Baseline:
        return cls(gains={k: float(v) for k, v in d["gains"].items()},
                   mae={k: float(v) for k, v in d["mae"].items()})


#: the layout of every JSON file of a tuning run: indent 1, keys in insertion order
JSON_LAYOUT = {"indent": 1, "sort_keys": False}


def agent_paths(out: Path, index: int) -> tuple[Path, Path]:
    """(state file, best file) of agent ``index`` under ``out``."""
    d = Path(out) / "agents"
    return d / f"agent-{index:02d}.json", d / f"agent-{index:02d}-best.json"


def save_agent(out: Path, st: AgentState) -> None:
    """Write the agent's whole state, then its best set (both atomically)."""
    sp, bp = agent_paths(out, st.index)
    atomic_write_json(sp, st.to_json(), **JSON_LAYOUT)
    atomic_write_json(bp, {"agent": st.index, **st.best}, **JSON_LAYOUT)


def load_agent(out: Path, index: int) -> AgentState | None:
    sp, _ = agent_paths(out, index)
    if not sp.exists():
        return None
    return AgentState.from_json(json.loads(sp.read_text(encoding="utf-8")))
