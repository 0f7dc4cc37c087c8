"""SARSA tuning of the attitude MFISMC's k1 and τ: the ``quadfmu tune`` verb (SPEC §5).

The paper (§3.2, §4) tunes the reaching gain k1 and the sliding-surface gain τ of
eq. (33) with SARSA, one learner per channel (φ/p, θ/q, ψ/r). Here:

- An *episode* is one whole experiment (one flight of length T1, default 20 s, on
  the paper's scenario, noise off unless asked). The three channel learners act in
  the same episode: each changes its own channel's (k1, τ), the assembly flies once,
  and each learner reads its own channel's errors from that one record.
- *State* of a channel: the pair (E_l, E_j) of mean absolute errors of its angle
  (e_l = x3d − x3) and rate (e_j = ẋ3d − x4) against the raw set-points
  (:func:`orchestrator.study.metrics.attitude_errors`), in degrees and degrees per second,
  each binned by the paper's thresholds with ``numpy.searchsorted(thr, E,
  side="right")`` (n thresholds give n + 1 bins; values beyond the last threshold
  fall in the last bin).
- *Actions*: (Δk1, Δτ) ∈ {−3, −1, 0, 1, 3} × {−0.2, 0, 0.2} (15) added to the
  channel's k1 and τ, each then kept ≥ its floor (``k1_floor`` = ``tau_floor`` =
  0.1 by default: the FMU needs τ > 0 and k1 ≥ 0).
- *Reward* (:func:`reward`): S = E_l + E_j with the ORIGINAL parameters, S̄ = Ē_l +
  Ē_j of the episode; 2 if S̄ < 0.5 S, 1 if 0.5 S ≤ S̄ < S, 0 if S̄ = S, −1 if
  S < S̄ < 1.5 S, −2 if S̄ ≥ 1.5 S (S = 0: 0 when S̄ = 0, else −2).
- *Update* (:func:`sarsa_update`): Q(s, a) += α (r + γ Q(s', a') − Q(s, a)), with a'
  drawn ε-greedily (:func:`epsilon_greedy`, ties broken at random) from s' by the
  channel's own seeded ``numpy.random.Generator``. ε decays geometrically per episode
  to a floor. The task is continuing: the parameters are never reset, so an agent
  walks through parameter space guided by Q.
- A flight that fails (SimulationError: the plant refuses a state, a parameter is
  refused) gives every channel −2, the parameters go back to the last set that flew
  and every channel stays in its state (s' = s).
- *Agents*: an agent is the three channel learners with their own seed (agent i has
  seed ``seed + i``; its channel c draws from ``default_rng([seed + i, c])``). Several
  agents run at once in separate processes; one agent's updates are never reordered.
- *Final choice* (:func:`final_choice`): among every parameter set flown as a whole
  episode (by any agent) whose S̄ is ≤ S in every channel, the one with the lowest
  total Σ_c S̄_c; the original qualifies, so no channel ever gets worse. It and the
  original are then re-flown with noise on (plant ``noise_std`` 0.005 rad,
  ``noise_std_rate`` 0 by default) under fresh seeds, and the spread is reported.
- *Nothing is lost*: after every episode each agent's complete state (Q-tables,
  generator states, parameters, pending actions, ε, episode log) is written
  atomically to ``agents/agent-NN.json`` and its best qualifying set to
  ``agents/agent-NN-best.json``; ``--resume`` continues from them and gives the same
  result as an uninterrupted run.

The pure parts (binning, reward, update, ε-greedy, the agent loop over an arbitrary
environment function, (de)serialisation, the final choice) need no FMI; the flying
part is :class:`FlightEnv`.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from orchestrator.cosim import files
from orchestrator.study.common import (
    PAPER_ASSEMBLY,
    REPO,
    Flight,
    build_assembly,
    fly,
    log,
    parallel_map,
)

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


# ---------------------------------------------------------------------------------------
# Pure parts
# ---------------------------------------------------------------------------------------


def bin_index(thresholds: Sequence[float], value: float) -> int:
    """The bin of one error: ``searchsorted(thresholds, value, side="right")``.

    A value equal to a threshold goes to the bin above it; a value beyond the last
    threshold goes to the last bin (index ``len(thresholds)``); a non-finite value
    (failed flight) also goes to the last bin.
    """
    if not math.isfinite(value):
        return len(thresholds)
    return int(np.searchsorted(np.asarray(thresholds, dtype=float), value, side="right"))


def channel_state(options: SarsaOptions, channel: str, mae: Mapping[str, float]) -> tuple:
    """(angle bin, rate bin) of a channel from the MAEs in degrees and degrees/s."""
    rate = RATE_OF[channel]
    return (bin_index(options.threshold(channel), mae[channel]),
            bin_index(options.threshold(rate), mae[rate]))


def channel_sums(mae: Mapping[str, float]) -> dict[str, float]:
    """S_l = E_l + E_j per channel."""
    return {c: float(mae[c] + mae[RATE_OF[c]]) for c in CHANNELS}


def reward(s_orig: float, s_bar: float) -> int:
    """The paper's reward of one channel (S of the original parameters, S̄ of the episode).

    2 if S̄ < 0.5 S; 1 if 0.5 S ≤ S̄ < S; 0 if S̄ = S; −1 if S < S̄ < 1.5 S; −2 if
    S̄ ≥ 1.5 S. With S = 0: 0 when S̄ = 0, else −2. A non-finite S̄ gives −2.
    """
    if not math.isfinite(s_bar):
        return -2
    if s_orig == 0:
        return 0 if s_bar == 0 else -2
    if s_bar < 0.5 * s_orig:
        return 2
    if s_bar < s_orig:
        return 1
    if s_bar == s_orig:
        return 0
    if s_bar < 1.5 * s_orig:
        return -1
    return -2


def sarsa_update(q: np.ndarray, s: tuple, a: int, r: float, s2: tuple, a2: int,
                 alpha: float, gamma: float) -> float:
    """Q(s, a) += α (r + γ Q(s', a') − Q(s, a)) in place; returns the TD error.

    Parameters
    ----------
    q : numpy.ndarray
        Q-table, indexed ``q[s + (a,)]`` (s a tuple of bins).
    s, s2 : tuple of int
        State and next state.
    a, a2 : int
        Action taken in s and the action chosen in s2.
    """
    td = r + gamma * q[tuple(s2) + (a2,)] - q[tuple(s) + (a,)]
    q[tuple(s) + (a,)] += alpha * td
    return float(td)


def epsilon_greedy(q_row: np.ndarray, epsilon: float, rng: np.random.Generator) -> int:
    """An ε-greedy action from one state's Q-values.

    Draws u ~ U[0, 1); if u < ε a uniform action, else a greedy one, ties broken
    uniformly (so an untried state does not always pick action 0).
    """
    q_row = np.asarray(q_row, dtype=float)
    if rng.random() < epsilon:
        return int(rng.integers(q_row.size))
    best = np.flatnonzero(q_row == q_row.max())
    return int(best[0]) if best.size == 1 else int(rng.choice(best))


def apply_action(k1: float, tau: float, action: tuple[float, float], k1_floor: float,
                 tau_floor: float) -> tuple[float, float]:
    """(k1 + Δk1, τ + Δτ), each kept ≥ its floor (rounded to 1e-9 against drift)."""
    dk, dt = action
    return max(k1_floor, round(k1 + dk, 9)), max(tau_floor, round(tau + dt, 9))


def qualifies(s_bar: Mapping[str, float], s_orig: Mapping[str, float]) -> bool:
    """True when no channel's S̄ exceeds the original S (all finite)."""
    return all(math.isfinite(s_bar[c]) and s_bar[c] <= s_orig[c] for c in CHANNELS)


def total(s: Mapping[str, float]) -> float:
    """Σ_c S_c over the three channels (degrees + degrees/s)."""
    return float(sum(s[c] for c in CHANNELS))


def final_choice(original: Mapping, candidates: Sequence[Mapping]) -> Mapping:
    """The final parameter set (SPEC §5).

    Parameters
    ----------
    original : Mapping
        ``{"gains": {...}, "S": {channel: S}}`` of the original parameters.
    candidates : sequence of Mapping
        Every jointly evaluated set, same form (failed flights have ``S`` None).

    Returns
    -------
    Mapping
        Among the candidates with S̄ ≤ S in every channel, the one with the lowest
        total Σ_c S̄_c; the original when none beats it (ties keep the earlier one,
        the original first). So no channel is ever worse than the original.
    """
    best, best_total = original, total(original["S"])
    for cand in candidates:
        s = cand.get("S")
        if s is None or not qualifies(s, original["S"]):
            continue
        t = total(s)
        if t < best_total:
            best, best_total = cand, t
    return best


# ---------------------------------------------------------------------------------------
# Agent state and its (de)serialisation
# ---------------------------------------------------------------------------------------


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


def new_agent(options: SarsaOptions, index: int, baseline: Baseline) -> AgentState:
    """Agent ``index`` at episode 0: zero Q, the original gains and its first actions."""
    seed = options.seed + index
    st = AgentState(
        index=index, seed=seed, episode=0, epsilon=options.epsilon,
        gains={k: float(baseline.gains[k]) for k in gain_names()},
        state={c: channel_state(options, c, baseline.mae) for c in CHANNELS},
        action={}, q={c: np.zeros(options.q_shape(c)) for c in CHANNELS},
        rng={c: channel_rng(seed, i) for i, c in enumerate(CHANNELS)},
        best={"episode": 0, "gains": {k: float(baseline.gains[k]) for k in gain_names()},
              "S": baseline.S, "mae": dict(baseline.mae), "total": total(baseline.S)},
    )
    for c in CHANNELS:
        st.action[c] = epsilon_greedy(st.q[c][st.state[c]], st.epsilon, st.rng[c])
    return st


#: an environment: (gains, episode seed) -> MAEs in degrees / degrees/s, or a str reason
Env = Callable[[Mapping, int], "Mapping | str"]


def episode_seed(agent_seed: int, episode: int) -> int:
    """A noise seed for one episode (used only when learning with noise on)."""
    return int((agent_seed * 100_003 + episode * 7_919 + 12_345) % (2**31 - 1))


def agent_step(st: AgentState, options: SarsaOptions, baseline: Baseline, env: Env) -> dict:
    """One SARSA episode of one agent, in place; returns its log entry.

    Apply every channel's pending action to its (k1, τ), fly once, bin each
    channel's (Ē_l, Ē_j) into s', reward it against the original S, choose a'
    ε-greedily in s', update Q(s, a), move on (s, a) ← (s', a'), decay ε.
    """
    acts = options.actions
    new = dict(st.gains)
    for c in CHANNELS:
        new[f"k1_{c}"], new[f"tau_{c}"] = apply_action(
            st.gains[f"k1_{c}"], st.gains[f"tau_{c}"], acts[st.action[c]],
            options.k1_floor, options.tau_floor)
    ep = st.episode + 1
    res = env(new, episode_seed(st.seed, ep))
    failed = res if isinstance(res, str) else None
    s_orig = baseline.S
    if failed is None:
        mae = {k: float(res[k]) for k in ERRORS}
        s_bar = channel_sums(mae)
    else:
        mae, s_bar = None, None
    entry = {"agent": st.index, "episode": ep, "gains": new, "mae": mae, "S": s_bar,
             "failed": failed, "epsilon": st.epsilon, "reward": {}, "state": {},
             "action": {}, "td": {}}
    for c in CHANNELS:
        if failed is None:
            r = reward(s_orig[c], s_bar[c])
            s2 = channel_state(options, c, mae)
        else:
            r, s2 = -2, st.state[c]
        a2 = epsilon_greedy(st.q[c][s2], st.epsilon, st.rng[c])
        td = sarsa_update(st.q[c], st.state[c], st.action[c], r, s2, a2,
                          options.alpha, options.gamma)
        entry["reward"][c] = r
        entry["state"][c] = [int(x) for x in s2]
        entry["action"][c] = list(acts[st.action[c]])
        entry["td"][c] = td
        st.state[c], st.action[c] = tuple(s2), a2
    if failed is None:
        st.gains = new
        entry["total"] = total(s_bar)
        entry["qualifies"] = qualifies(s_bar, s_orig)
        if entry["qualifies"] and entry["total"] < st.best["total"]:
            st.best = {"episode": ep, "gains": dict(new), "S": s_bar, "mae": mae,
                       "total": entry["total"]}
    else:
        entry["total"], entry["qualifies"] = None, False
    st.episode = ep
    st.epsilon = max(options.epsilon_min, st.epsilon * options.epsilon_decay)
    st.log.append(entry)
    return entry


def atomic_write_json(path: Path, obj) -> None:
    """JSON (indent 1, keys in insertion order) written atomically."""
    files.atomic_write_json(path, obj, indent=1, sort_keys=False)


def agent_paths(out: Path, index: int) -> tuple[Path, Path]:
    """(state file, best file) of agent ``index`` under ``out``."""
    d = Path(out) / "agents"
    return d / f"agent-{index:02d}.json", d / f"agent-{index:02d}-best.json"


def save_agent(out: Path, st: AgentState) -> None:
    """Write the agent's whole state, then its best set (both atomically)."""
    sp, bp = agent_paths(out, st.index)
    atomic_write_json(sp, st.to_json())
    atomic_write_json(bp, {"agent": st.index, **st.best})


def load_agent(out: Path, index: int) -> AgentState | None:
    sp, _ = agent_paths(out, index)
    if not sp.exists():
        return None
    return AgentState.from_json(json.loads(sp.read_text(encoding="utf-8")))


def progress_line(st: AgentState, entry: Mapping, episodes: int, baseline: Baseline) -> str:
    r = " ".join(f"{c} {entry['reward'][c]:+d}" for c in CHANNELS)
    if entry["failed"]:
        s = f"FAILED ({str(entry['failed'])[:60]})"
    else:
        s = "S̄ " + " ".join(f"{entry['S'][c]:.4f}" for c in CHANNELS)
    return (f"tune: agent {st.index} episode {entry['episode']}/{episodes}: R {r} | {s} | "
            f"best total {st.best['total']:.4f} (original {total(baseline.S):.4f}) "
            f"eps {entry['epsilon']:.3f}")


def run_agent(out: Path, options: SarsaOptions, baseline: Baseline, index: int, env: Env,
              episodes: int | None = None, stop_after: int | None = None,
              progress: Callable[[str], None] | None = None) -> AgentState:
    """Run (or continue) one agent until ``episodes`` episodes are done.

    Parameters
    ----------
    out : Path
        Run folder; the agent's state is loaded from it when present (resume) and
        written after every episode.
    options : SarsaOptions
    baseline : Baseline
        Original gains and MAEs (S per channel).
    index : int
        Agent number (seed ``options.seed + index``).
    env : callable
        ``env(gains, seed) -> {error: MAE}`` in degrees and degrees/s, or a str (failure).
    episodes : int, optional
        Target episode count (default ``options.episodes``).
    stop_after : int, optional
        Stop after this many episodes in this call (to test interruption).
    progress : callable, optional
        Receives one line per episode.
    """
    episodes = options.episodes if episodes is None else episodes
    st = load_agent(out, index)
    if st is None:
        st = new_agent(options, index, baseline)
        save_agent(out, st)
    done_here = 0
    while st.episode < episodes and (stop_after is None or done_here < stop_after):
        entry = agent_step(st, options, baseline, env)
        save_agent(out, st)
        done_here += 1
        if progress:
            progress(progress_line(st, entry, episodes, baseline))
    return st


# ---------------------------------------------------------------------------------------
# Flying
# ---------------------------------------------------------------------------------------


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
    """

    flight: Flight
    roles: object = None
    noise: bool = False
    noise_std: float = 0.005
    noise_std_rate: float = 0.0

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
            rec = fly(f)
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


def _agent_job(job: AgentJob) -> int:
    st = run_agent(Path(job.out), job.options, job.baseline, job.index, job.env, progress=log)
    return st.episode


def _learning_flight_job(item) -> dict | str:
    env, gains, seed = item
    return env(gains, seed)


def _refly_job(item) -> dict | str:
    env, gains, seed = item
    return env.fly(gains, seed=seed, noise=True)


def original_gains(flight: Flight, attitude: str) -> dict[str, float]:
    """k1 and τ the attitude component flies with: override, else assembly, else FMU start."""
    from orchestrator.cosim.fmu import fmu_info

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


# ---------------------------------------------------------------------------------------
# Plots and report
# ---------------------------------------------------------------------------------------


def plot_learning(logs: Sequence[Sequence[Mapping]], baseline: Baseline, path: Path) -> None:
    """Reward and S̄ per channel vs episode, one line per agent."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for i, c in enumerate(CHANNELS):
        for lg in logs:
            if not lg:
                continue
            ag = lg[0]["agent"]
            ep = np.array([e["episode"] for e in lg])
            r = np.array([e["reward"][c] for e in lg], dtype=float)
            s = np.array([e["S"][c] if e["S"] else np.nan for e in lg])
            k = min(10, len(r))
            ma = np.convolve(r, np.ones(k) / k, mode="valid")
            (line,) = axs[0, i].plot(ep, r, ".", ms=3, alpha=0.4)
            axs[0, i].plot(ep[k - 1:], ma, color=line.get_color(), label=f"agent {ag}")
            axs[1, i].plot(ep, s, color=line.get_color(), lw=0.9, label=f"agent {ag}")
        axs[1, i].axhline(baseline.S[c], color="k", ls="--", lw=1, label="original S")
        axs[0, i].set_title(f"channel {c}/{RATE_OF[c]}")
        axs[0, i].set_ylabel("reward (dots; line: mean of 10)")
        axs[1, i].set_ylabel(f"S̄ = Ē_{c} + Ē_{RATE_OF[c]} (deg, deg/s)")
        axs[1, i].set_xlabel("episode")
        axs[0, i].set_ylim(-2.3, 2.3)
        axs[1, i].legend(fontsize=7)
    axs[0, 0].legend(fontsize=7)
    fig.suptitle("SARSA tuning of the MFISMC (k1, τ): learning curves")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_fig8(before: Mapping, after: Mapping, noise_before: Mapping, noise_after: Mapping,
              path: Path) -> None:
    """The paper's Fig. 8: MAE per angle and rate, original vs tuned (noise off and on)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2))
    groups = (("Euler angles", ("phi", "theta", "psi"), "MAE (deg)"),
              ("body rates", ("p", "q", "r"), "MAE (deg/s)"))
    w = 0.2
    for ax, (title, names, unit) in zip(axs, groups, strict=True):
        x = np.arange(len(names))
        ax.bar(x - 1.5 * w, [before[n] for n in names], w, label="original, noise off",
               color="tab:gray")
        ax.bar(x - 0.5 * w, [after[n] for n in names], w, label="SARSA-tuned, noise off",
               color="tab:blue")
        for off, sp, col, lab in ((0.5, noise_before, "tab:gray", "original, noise on"),
                                  (1.5, noise_after, "tab:blue", "SARSA-tuned, noise on")):
            if names[0] in sp:
                ax.bar(x + off * w, [sp[n]["mean"] for n in names], w,
                       yerr=[sp[n]["sd"] for n in names], color=col, alpha=0.45,
                       hatch="//", label=lab, capsize=3)
        ax.set_xticks(x, names)
        ax.set_ylabel(unit)
        ax.set_title(title)
        ax.legend(fontsize=7)
    fig.suptitle("MAE of the attitude errors before and after SARSA (cf. the paper's Fig. 8)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fmt_spread(sp: Mapping, k: str) -> str:
    if k not in sp:
        return "n/a"
    d = sp[k]
    return f"{d['mean']:.4f} ± {d['sd']:.4f} [{d['min']:.4f}, {d['max']:.4f}]"


def write_report(out: Path, summary: Mapping) -> None:
    """``tune.md``: settings, gains, MAEs, reductions beside the paper, noise-on spread."""
    b, t = summary["original"], summary["tuned"]
    o = summary["options"]
    lines = [
        "# SARSA tuning of the attitude MFISMC (k1, τ)", "",
        f"Assembly `{summary['assembly']}`, episode length T1 = {summary['t1']:g} s, "
        f"learning with noise {'on' if summary['learn_noise'] else 'off'}; "
        f"{o['agents']} agents × {summary['episodes']} episodes "
        f"({summary['flights']} learning flights with the original, "
        f"{summary['failed_flights']} failed), seed {o['seed']}, "
        f"α = {o['alpha']}, γ = {o['gamma']}, ε = {o['epsilon']} × {o['epsilon_decay']}"
        f"/episode down to {o['epsilon_min']}, floors k1 ≥ {o['k1_floor']}, "
        f"τ ≥ {o['tau_floor']}.", "",
        f"Chosen: {summary['chosen_from']}.", "",
        "## Gains", "",
        "| channel | k1 original | k1 tuned | τ original | τ tuned |",
        "|---|---|---|---|---|",
    ]
    for c in CHANNELS:
        lines.append(f"| {c} | {b['gains'][f'k1_{c}']:g} | {t['gains'][f'k1_{c}']:g} | "
                     f"{b['gains'][f'tau_{c}']:g} | {t['gains'][f'tau_{c}']:g} |")
    lines += [
        "", "## MAE against the raw set-points, noise off (deg, deg/s)", "",
        "| channel | E_l before | E_l after | E_j before | E_j after | S before | S after "
        "| change of S | paper |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in CHANNELS:
        j = RATE_OF[c]
        lines.append(
            f"| {c}/{j} | {b['mae'][c]:.4f} | {t['mae'][c]:.4f} | {b['mae'][j]:.4f} | "
            f"{t['mae'][j]:.4f} | {b['S'][c]:.4f} | {t['S'][c]:.4f} | "
            f"{summary['reduction'][c]:+.2f} % | {PAPER_REDUCTION[c]:+.2f} % |")
    nb, na = summary["noise"]["original"], summary["noise"]["tuned"]
    lines += [
        "", f"## Noise on: {nb['n']} re-flights each, plant noise_std = "
        f"{summary['noise']['noise_std']:g} rad, noise_std_rate = "
        f"{summary['noise']['noise_std_rate']:g} rad/s, fresh seeds "
        f"{summary['noise']['seeds']}", "",
        "mean ± sd [min, max] (deg, deg/s)", "",
        "| quantity | original | tuned |", "|---|---|---|",
    ]
    for k in (*ERRORS, *(f"S_{c}" for c in CHANNELS)):
        lines.append(f"| {k} | {_fmt_spread(nb, k)} | {_fmt_spread(na, k)} |")
    pr = summary["noise"].get("paired_change", {})
    if pr:
        lines += ["", "Paired change of S (same seed, tuned vs original), mean ± sd: " + ", ".join(
            f"{c} {pr[c]['mean']:+.2f} ± {pr[c]['sd']:.2f} %" for c in CHANNELS) + "."]
    lines += ["", "## Notes", ""]
    share = {c: b["mae"][RATE_OF[c]] / b["S"][c] if b["S"][c] else float("nan")
             for c in CHANNELS}
    lines.append("- Share of the rate error E_j in the original S: " + ", ".join(
        f"{c} {100 * share[c]:.0f} %" for c in CHANNELS) + ". The errors are taken against "
        "the raw set-points (SPEC §7): φ̇d and θ̇d are central differences of the commanded "
        "φd, θd, whose step-to-step jumps no attitude gain can follow, so E_p and E_q have a "
        "floor that k1 and τ barely move.")
    if pr:
        worse = [c for c in CHANNELS if pr[c]["mean"] > 0]
        if worse:
            lines.append("- With noise on, the tuned set is WORSE than the original in "
                         + ", ".join(worse) + " (paired change above): the set was chosen "
                         "noise-free; k1·tanh(k2·s2) passes the angle noise (τ·e3 in s2) to "
                         "the torques, the more so the larger k1 and τ, and the channels are "
                         "coupled through the position loop.")
        else:
            lines.append("- With noise on, the tuned set is no worse than the original in "
                         "any channel (paired change above).")
    lines += [
        "", "## Figures", "",
        *((["Reward and S̄ per channel vs episode (one line per agent):", "",
            "![learning curve](learning_curve.png)", ""])
          if (out / "learning_curve.png").exists() else []),
        "MAEs before/after per channel (the paper's Fig. 8):", "",
        "![Fig. 8](fig8_mae.png)", "",
        "## Files", "",
        "- `tuned.json`: the chosen k1, τ (AttitudeMFISMC parameter names).",
        "- `summary.json`: every figure of this page; `original.json`: the baseline flight.",
        "- `agents/agent-NN.json`: Q-tables, generator states, episode log (written after "
        "every episode); `agents/agent-NN-best.json`: the agent's best qualifying set.",
        "",
        f"Wall time: {summary['wall_time_s']:.0f} s for this invocation"
        + (" (resumed)" if summary.get("resumed") else "") + ".",
    ]
    if summary.get("updated_defaults"):
        lines += ["", f"Written to `{summary['updated_defaults']}`: the copy "
                  "`quadfmu reproduce` re-flies."]
    (Path(out) / "tune.md").write_text("\n".join(lines) + "\n", encoding="utf-8")


# ---------------------------------------------------------------------------------------
# The verb
# ---------------------------------------------------------------------------------------

_OPTION_FLAGS = ("episodes", "agents", "seed", "alpha", "gamma", "epsilon", "epsilon_decay",
                 "epsilon_min", "k1_floor", "tau_floor")


def _options_from_args(args) -> SarsaOptions:
    kw = {k: getattr(args, k) for k in _OPTION_FLAGS if getattr(args, k) is not None}
    if args.thresholds:
        kw["thresholds"] = tuple(json.loads(Path(args.thresholds).read_text()).items())
    return SarsaOptions(**kw)


def _settings_from_args(args) -> dict:
    from orchestrator.study.verbs import parse_sets

    return {
        "assembly": str(Path(args.assembly).resolve()),
        "fmu_dir": str(Path(args.fmu_dir).resolve()) if args.fmu_dir else None,
        "t1": 20.0 if args.t1 is None else float(args.t1),
        "params": parse_sets(args.set),
        "learn_noise": bool(args.noise),
        "noise_std": 0.005 if args.noise_std is None else float(args.noise_std),
        "noise_std_rate": 0.0 if args.noise_std_rate is None else float(args.noise_std_rate),
        "refly": 5 if args.refly is None else int(args.refly),
    }


def make_env(settings: Mapping) -> FlightEnv:
    """The FlightEnv a run's settings describe."""
    f = Flight(assembly=settings["assembly"], fmu_dir=settings["fmu_dir"],
               t_end=settings["t1"], params=dict(settings["params"]), label="tune")
    roles = _roles(build_assembly(f))
    return FlightEnv(flight=f, roles=roles, noise=settings["learn_noise"],
                     noise_std=settings["noise_std"], noise_std_rate=settings["noise_std_rate"])


def evaluate(out: Path, env, baseline: Baseline, chosen: Mapping, chosen_from: str,
             options: SarsaOptions, settings: Mapping, logs: Sequence, workers: int) -> dict:
    """Re-fly the original and the chosen set with noise on; the summary and figures.

    Shared by a tuning run and by ``--refly-only`` (``logs`` empty: no learning).
    """
    tuned = {k: float(chosen["gains"][k]) for k in gain_names()}
    cands = [e for lg in logs for e in lg]
    seeds = refly_seeds(options.seed, settings["refly"])
    items = [(env, g, s) for g in (baseline.gains, tuned) for s in seeds]
    log(f"tune: re-flying the original and the tuned set with noise on, seeds {seeds}")
    runs = parallel_map(_refly_job, items, workers=workers) if items else []
    n = len(seeds)
    nb, na = runs[:n], runs[n:]
    paired = {}
    ok = [(x, y) for x, y in zip(nb, na, strict=True)
          if not isinstance(x, str) and not isinstance(y, str)]
    if ok:
        for c in CHANNELS:
            ch = np.array([reduction(channel_sums(x)[c], channel_sums(y)[c]) for x, y in ok])
            paired[c] = {"mean": float(ch.mean()),
                         "sd": float(ch.std(ddof=1)) if ch.size > 1 else 0.0}
    s_after = channel_sums(chosen["mae"])
    summary = {
        "assembly": settings["assembly"], "t1": settings["t1"],
        "learn_noise": settings["learn_noise"], "options": options.to_json(),
        "episodes": options.episodes, "flights": sum(len(lg) for lg in logs) + 1,
        "failed_flights": sum(1 for e in cands if e["failed"]),
        "chosen_from": chosen_from,
        "original": {"gains": dict(baseline.gains), "mae": dict(baseline.mae), "S": baseline.S},
        "tuned": {"gains": tuned, "mae": dict(chosen["mae"]), "S": s_after},
        "reduction": {c: reduction(baseline.S[c], s_after[c]) for c in CHANNELS},
        "paper_reduction": PAPER_REDUCTION,
        "noise": {"noise_std": settings["noise_std"], "noise_std_rate": settings["noise_std_rate"],
                  "seeds": seeds, "original": summarise_spread(nb), "tuned": summarise_spread(na),
                  "paired_change": paired, "runs_original": nb, "runs_tuned": na},
    }
    if logs:
        plot_learning(logs, baseline, out / "learning_curve.png")
    plot_fig8(baseline.mae, chosen["mae"], summary["noise"]["original"],
              summary["noise"]["tuned"], out / "fig8_mae.png")
    return summary


def refly_only(out: Path, options: SarsaOptions, settings: Mapping, tuned: Mapping,
               workers: int | None = None) -> dict:
    """No learning: fly the original and a given tuned set (the committed copy by default)
    noise off, then re-fly both with noise on; same report as a tuning run."""
    from orchestrator.study.common import default_workers

    t_start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = make_env(settings)
    gains = original_gains(env.flight, env.attitude)
    seed = episode_seed(options.seed, 0)
    runs = parallel_map(_learning_flight_job, [(env, gains, seed), (env, dict(tuned), seed)],
                        workers=workers or default_workers())
    for name, r in zip(("original", "tuned"), runs, strict=True):
        if isinstance(r, str):
            raise RuntimeError(f"the {name} parameters do not fly: {r}")
    baseline = Baseline(gains=gains, mae=runs[0])
    chosen = {"gains": dict(tuned), "mae": runs[1], "S": channel_sums(runs[1])}
    summary = evaluate(out, env, baseline, chosen, "the committed tuned gains "
                       f"({TUNED_PATH.relative_to(REPO)}), re-flown", replace(options, episodes=0),
                       settings, [], workers or default_workers())
    summary["wall_time_s"] = time.perf_counter() - t_start
    atomic_write_json(out / "summary.json", summary)
    atomic_write_json(out / "tuned.json", dict(tuned))
    write_report(out, summary)
    return summary


def tune(out: Path, options: SarsaOptions, settings: Mapping, workers: int | None = None,
         resume: bool = False, update_defaults: bool = False) -> dict:
    """The whole tuning run (also used by the tests); returns the summary dict.

    Parameters
    ----------
    out : Path
        Run folder (created); holds config, baseline, agents' states and results.
    options : SarsaOptions
    settings : Mapping
        Assembly, FMU folder, T1, base overrides, noise and re-flight settings (see
        :func:`_settings_from_args`).
    workers : int, optional
        Processes (default: one per agent, at most the CPU count).
    resume : bool
        Continue the run stored in ``out`` (its config must match).
    update_defaults : bool
        Also write the committed :data:`TUNED_PATH`.
    """
    from orchestrator.study.common import default_workers

    t_start = time.perf_counter()
    out = Path(out)
    cfg_path = out / "config.json"
    config = {"options": options.to_json(), "settings": dict(settings)}
    if resume:
        if not cfg_path.exists():
            raise ValueError(f"--resume: no config.json in {out}")
        stored = json.loads(cfg_path.read_text(encoding="utf-8"))
        if stored != json.loads(json.dumps(config)):
            raise ValueError(f"--resume: the options differ from the run stored in {out}: "
                             "pass the same options (a larger --episodes is allowed)")
    else:
        if cfg_path.exists():
            raise ValueError(f"{out} already holds a run: use --resume or another --out")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(cfg_path, config)

    env = make_env(settings)
    base_path = out / "original.json"
    if base_path.exists():
        baseline = Baseline.from_json(json.loads(base_path.read_text(encoding="utf-8")))
    else:
        gains = original_gains(env.flight, env.attitude)
        log(f"tune: flying the original parameters {gains}")
        res = env(gains, episode_seed(options.seed, 0))
        if isinstance(res, str):
            raise RuntimeError(f"the original parameters do not fly: {res}")
        baseline = Baseline(gains=gains, mae=res)
        atomic_write_json(base_path, baseline.to_json())
    log("tune: original S = " + ", ".join(f"{c} {baseline.S[c]:.4f}" for c in CHANNELS)
        + f" (total {total(baseline.S):.4f})")

    workers = min(options.agents, default_workers()) if workers is None else workers
    jobs = [AgentJob(str(out), options, baseline, i, env) for i in range(options.agents)]
    parallel_map(_agent_job, jobs, workers=workers)
    states = [load_agent(out, i) for i in range(options.agents)]
    logs = [st.log for st in states]

    orig = {"gains": dict(baseline.gains), "S": baseline.S, "mae": dict(baseline.mae)}
    cands = [e for lg in logs for e in lg]
    chosen = final_choice(orig, cands)
    if chosen is orig:
        chosen_from = "the original parameters (no evaluated set beat them in every channel)"
    else:
        chosen_from = f"agent {chosen['agent']}, episode {chosen['episode']}"
    tuned = {k: float(chosen["gains"][k]) for k in gain_names()}
    atomic_write_json(out / "tuned.json", tuned)
    atomic_write_json(out / "best.json", {"chosen_from": chosen_from, "gains": tuned,
                                          "S": chosen["S"], "mae": chosen["mae"]})

    summary = evaluate(out, env, baseline, chosen, chosen_from, options, settings, logs, workers)
    summary["resumed"] = bool(resume)
    if update_defaults:
        atomic_write_json(TUNED_PATH, tuned)
        summary["updated_defaults"] = str(TUNED_PATH.relative_to(REPO))
    summary["wall_time_s"] = time.perf_counter() - t_start
    atomic_write_json(out / "summary.json", summary)
    write_report(out, summary)
    return summary


def cmd_tune(args) -> int:
    from orchestrator.study.common import REPO as _REPO
    from orchestrator.study.verbs import new_out_dir, usage_error

    try:
        options = _options_from_args(args)
        settings = _settings_from_args(args)
    except (ValueError, OSError) as e:
        return usage_error(str(e))
    if args.resume and not args.out:
        return usage_error("--resume needs --out (the folder of the run to continue)")
    out = Path(args.out) if args.out else new_out_dir(_REPO / "results", "tune")
    if args.resume and (out / "config.json").exists():
        # the stored run's options stand; a larger --episodes extends it
        stored = json.loads((out / "config.json").read_text(encoding="utf-8"))
        stored_opts = SarsaOptions.from_json(stored["options"])
        given = {k: getattr(args, k) for k in _OPTION_FLAGS if getattr(args, k) is not None}
        clash = [k for k, v in given.items() if k != "episodes" and getattr(stored_opts, k) != v]
        if clash:
            return usage_error(f"--resume: {', '.join(clash)} differ from the stored run in {out}")
        if args.episodes is not None and args.episodes < stored_opts.episodes:
            return usage_error(f"--resume: --episodes {args.episodes} is below the stored run's "
                        f"{stored_opts.episodes}")
        options = replace(stored_opts, episodes=args.episodes or stored_opts.episodes)
        settings = stored["settings"]
        stored["options"] = options.to_json()
        atomic_write_json(out / "config.json", stored)
    try:
        if args.refly_only:
            if args.resume or args.update_defaults:
                return usage_error("--refly-only learns nothing: it takes neither --resume nor "
                            "--update-defaults")
            committed = json.loads(TUNED_PATH.read_text(encoding="utf-8"))
            s = refly_only(out, options, settings, committed, workers=args.workers)
        else:
            s = tune(out, options, settings, workers=args.workers, resume=args.resume,
                     update_defaults=args.update_defaults)
    except (ValueError, RuntimeError, OSError) as e:
        return usage_error(str(e))
    print(f"wrote {out}/tune.md, tuned.json, summary.json, learning_curve.png, fig8_mae.png")
    print("tuned " + ", ".join(f"{k} {v:g}" for k, v in s["tuned"]["gains"].items()))
    for c in CHANNELS:
        print(f"{c}/{RATE_OF[c]}: S {s['original']['S'][c]:.4f} -> {s['tuned']['S'][c]:.4f} "
              f"({s['reduction'][c]:+.2f} %; paper {PAPER_REDUCTION[c]:+.2f} %)")
    print(f"wall time {s['wall_time_s']:.0f} s")
    if args.update_defaults:
        print(f"wrote {TUNED_PATH.relative_to(_REPO)}: the copy `quadfmu reproduce` re-flies")
    return 0


def register(subparsers) -> None:
    """Add the ``tune`` verb."""
    d = SarsaOptions()
    p = subparsers.add_parser(
        "tune", help="SARSA tuning of the attitude MFISMC's k1 and tau (paper §3.2, §4)",
        description="SARSA tuning of k1 and tau per attitude channel (SPEC §5). Writes "
                    "Q-tables, episode logs and best parameters after every episode; "
                    "--resume continues an interrupted run with the same result.",
    )
    p.add_argument("--assembly", default=str(PAPER_ASSEMBLY), help="assembly file")
    p.add_argument("--fmu-dir", default=None, help="FMU folder (default: the assembly's)")
    p.add_argument("--t1", type=float, default=None, help="episode length T1, s (default 20)")
    p.add_argument("--episodes", type=int, default=None,
                   help=f"episodes per agent (default {d.episodes})")
    p.add_argument("--agents", type=int, default=None,
                   help=f"independently seeded agents (default {d.agents})")
    p.add_argument("--workers", type=int, default=None,
                   help="processes (default: one per agent, at most the CPU count)")
    p.add_argument("--seed", type=int, default=None, help=f"base seed (default {d.seed})")
    p.add_argument("--alpha", type=float, default=None, help=f"learning rate (default {d.alpha})")
    p.add_argument("--gamma", type=float, default=None, help=f"discount (default {d.gamma})")
    p.add_argument("--epsilon", type=float, default=None,
                   help=f"initial exploration (default {d.epsilon})")
    p.add_argument("--epsilon-decay", type=float, default=None,
                   help=f"factor on epsilon per episode (default {d.epsilon_decay})")
    p.add_argument("--epsilon-min", type=float, default=None,
                   help=f"floor of epsilon (default {d.epsilon_min})")
    p.add_argument("--k1-floor", type=float, default=None,
                   help=f"k1 kept >= this (default {d.k1_floor})")
    p.add_argument("--tau-floor", type=float, default=None,
                   help=f"tau kept >= this (default {d.tau_floor})")
    p.add_argument("--thresholds", default=None,
                   help="JSON file {error: [thresholds]} overriding the paper's (deg, deg/s)")
    p.add_argument("--noise", action="store_true", help="learn with measurement noise on")
    p.add_argument("--noise-std", type=float, default=None,
                   help="plant noise_std for noisy flights, rad (default 0.005)")
    p.add_argument("--noise-std-rate", type=float, default=None,
                   help="plant noise_std_rate for noisy flights, rad/s (default 0)")
    p.add_argument("--refly", type=int, default=None,
                   help="noise-on re-flights of the original and tuned sets (default 5)")
    p.add_argument("--set", action="append", metavar="COMP.VAR=VALUE",
                   help="base parameter override for every flight (repeatable)")
    p.add_argument("--out", default=None, help="run folder (default: new folder in results/)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--refly-only", action="store_true",
                   help="learn nothing: re-fly the original and the committed tuned gains "
                        "(noise off, then noise on) and report them like a tuning run")
    p.add_argument("--update-defaults", action="store_true",
                   help="also write src/controller_fmu/data/mfismc_tuned.json (the copy "
                        "`quadfmu reproduce` re-flies)")
    p.set_defaults(func=cmd_tune)
