"""The pure parts of SARSA (binning, reward, update, ε-greedy, final choice) and the
agent loop over an arbitrary environment function; no FMI."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from orchestrator.study.tune.options import CHANNELS, ERRORS, RATE_OF, SarsaOptions, gain_names
from orchestrator.study.tune.state import (
    AgentState,
    Baseline,
    channel_rng,
    channel_sums,
    load_agent,
    save_agent,
    total,
)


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


def final_choice(original: Mapping, candidates: Sequence[Mapping]) -> Mapping:
    """The final parameter set (docs/experiments.md, Final choice).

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
