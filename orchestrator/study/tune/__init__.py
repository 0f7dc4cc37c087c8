"""SARSA tuning of the attitude MFISMC's k1 and τ: the ``quadfmu tune`` verb
(docs/experiments.md, SARSA).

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
  agents run at once on the :class:`~orchestrator.study.executor.Executor` (separate
  processes, or the workers of a Dask scheduler); one agent's updates are never
  reordered.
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

The modules: :mod:`.options` (constants and :class:`SarsaOptions`), :mod:`.state`
(agent state and its files), :mod:`.learn` (the pure SARSA parts and the agent
loop), :mod:`.flight` (flying an assembly), :mod:`.run` (a whole tuning run),
:mod:`.report` (``tune.md`` and the figures), :mod:`.verb` (the ``quadfmu tune`` verb).
"""

from orchestrator.cosim.files import atomic_write_json
from orchestrator.study.tune.flight import (
    AgentJob,
    FlightEnv,
    mae_degrees,
    make_env,
    original_gains,
    reduction,
    refly_seeds,
    summarise_spread,
)
from orchestrator.study.tune.learn import (
    Env,
    agent_step,
    apply_action,
    bin_index,
    channel_state,
    episode_seed,
    epsilon_greedy,
    final_choice,
    new_agent,
    progress_line,
    qualifies,
    reward,
    run_agent,
    sarsa_update,
)
from orchestrator.study.tune.options import (
    CHANNELS,
    ERRORS,
    PAPER_GAINS,
    PAPER_REDUCTION,
    PAPER_THRESHOLDS,
    RATE_OF,
    TUNED_PATH,
    SarsaOptions,
    TuneCommand,
    TuneSettings,
    gain_names,
)
from orchestrator.study.tune.report import plot_fig8, plot_learning, write_report
from orchestrator.study.tune.run import evaluate, refly_only, run
from orchestrator.study.tune.state import (
    JSON_LAYOUT,
    AgentState,
    Baseline,
    agent_paths,
    channel_rng,
    channel_sums,
    load_agent,
    save_agent,
    total,
)
from orchestrator.study.tune.verb import cmd_tune, register

__all__ = [
    "CHANNELS", "ERRORS", "JSON_LAYOUT", "PAPER_GAINS", "PAPER_REDUCTION", "PAPER_THRESHOLDS",
    "RATE_OF",
    "TUNED_PATH", "AgentJob", "AgentState", "Baseline", "Env", "FlightEnv", "SarsaOptions",
    "TuneCommand", "TuneSettings",
    "agent_paths", "agent_step", "apply_action", "atomic_write_json", "bin_index",
    "channel_rng", "channel_state", "channel_sums", "cmd_tune", "episode_seed",
    "epsilon_greedy", "evaluate", "final_choice", "gain_names", "load_agent", "mae_degrees",
    "make_env", "new_agent", "original_gains", "plot_fig8", "plot_learning", "progress_line",
    "qualifies", "reduction", "refly_only", "refly_seeds", "register", "reward", "run", "run_agent",
    "sarsa_update", "save_agent", "summarise_spread", "total", "write_report",
]
