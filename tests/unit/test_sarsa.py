"""SARSA tuning, the parts that need no FMI (docs/experiments.md, SARSA;
orchestrator/study/tune/)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from orchestrator.study import tune as sarsa
from orchestrator.study.tune import (
    CHANNELS,
    PAPER_THRESHOLDS,
    AgentState,
    Baseline,
    SarsaOptions,
    apply_action,
    bin_index,
    channel_state,
    epsilon_greedy,
    final_choice,
    reward,
    run_agent,
    sarsa_update,
)

# ---------------------------------------------------------------------------------------
# thresholds and binning
# ---------------------------------------------------------------------------------------


def test_paper_thresholds_copied_exactly():
    thr = dict(PAPER_THRESHOLDS)
    assert thr["phi"] == (0, 0.06, 0.08, 0.1, 0.12, 0.15, 0.18)
    assert thr["theta"] == (0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5)
    assert thr["psi"] == (0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45)
    assert thr["p"] == (0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55)
    assert thr["q"] == (0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7)
    assert thr["r"] == (0.1, 0.15, 0.2, 0.22, 0.28, 0.3, 0.32, 0.35, 0.37, 0.4, 0.42, 0.45,
                        0.5)
    o = SarsaOptions()
    assert o.q_shape("phi") == (8, 9, 15)
    assert o.q_shape("theta") == (10, 12, 15)
    assert o.q_shape("psi") == (10, 14, 15)


def test_bin_between_at_and_beyond_thresholds():
    thr = (0.1, 0.15, 0.2)
    assert bin_index(thr, 0.0) == 0  # below the first
    assert bin_index(thr, 0.05) == 0
    assert bin_index(thr, 0.1) == 1  # side="right": equality goes up
    assert bin_index(thr, 0.12) == 1  # between
    assert bin_index(thr, 0.15) == 2
    assert bin_index(thr, 0.2) == 3  # equal to the last: the last bin
    assert bin_index(thr, 7.0) == 3  # beyond the last: the last bin
    assert bin_index(thr, math.nan) == 3  # a failed flight: the last bin
    for v in np.linspace(-1, 1, 41):
        assert bin_index(thr, v) == int(np.searchsorted(thr, v, side="right"))
    # the paper's s_phi starts at 0: an MAE of exactly 0 is in bin 1, never bin 0
    assert bin_index(dict(PAPER_THRESHOLDS)["phi"], 0.0) == 1


def test_channel_state_uses_degrees_pairs():
    o = SarsaOptions()
    mae = {"phi": 0.119, "p": 2.23, "theta": 0.1, "q": 0.2, "psi": 0.063, "r": 0.3057}
    assert channel_state(o, "phi", mae) == (4, 8)  # 0.1 <= 0.119 < 0.12; p beyond 0.55
    assert channel_state(o, "theta", mae) == (1, 1)  # both at a threshold: side="right"
    assert channel_state(o, "psi", mae) == (1, 6)  # 0.05 <= .063 < .1; .3 <= .3057 < .32


def test_thresholds_configurable_and_checked():
    o = SarsaOptions(thresholds=(("p", (1.0, 2.0, 3.0)),))
    assert o.threshold("p") == (1.0, 2.0, 3.0)
    assert o.threshold("phi") == dict(PAPER_THRESHOLDS)["phi"]  # the rest stay the paper's
    assert o.q_shape("phi") == (8, 4, 15)
    assert SarsaOptions.from_json(json.loads(json.dumps(o.to_json()))) == o
    with pytest.raises(ValueError, match="ascending"):
        SarsaOptions(thresholds=(("q", (0.3, 0.2)),))
    with pytest.raises(ValueError, match="unknown"):
        SarsaOptions(thresholds=(("x", (0.3,)),))


# ---------------------------------------------------------------------------------------
# reward
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("s_bar", "expected"),
    [
        (0.0, 2), (0.49, 2),
        (0.5, 1),  # 0.5 S exactly: band 1
        (0.75, 1), (0.999, 1),
        (1.0, 0),  # S exactly
        (1.001, -1), (1.49, -1),
        (1.5, -2),  # 1.5 S exactly: band -2
        (3.0, -2), (math.inf, -2), (math.nan, -2),
    ],
)
def test_reward_bands_and_edges(s_bar, expected):
    assert reward(2.0, 2.0 * s_bar if math.isfinite(s_bar) else s_bar) == expected


def test_reward_with_zero_original():
    assert reward(0.0, 0.0) == 0
    assert reward(0.0, 1e-12) == -2


# ---------------------------------------------------------------------------------------
# SARSA update, epsilon-greedy, actions
# ---------------------------------------------------------------------------------------


def test_sarsa_update_hand_worked():
    q = np.zeros((2, 2, 3))
    q[0, 1, 2] = 1.0  # Q(s, a)
    q[1, 0, 0] = 2.0  # Q(s', a')
    # td = r + gamma Q(s',a') - Q(s,a) = 1 + 0.9*2 - 1 = 1.8; Q(s,a) = 1 + 0.5*1.8 = 1.9
    td = sarsa_update(q, (0, 1), 2, 1.0, (1, 0), 0, alpha=0.5, gamma=0.9)
    assert td == pytest.approx(1.8)
    assert q[0, 1, 2] == pytest.approx(1.9)
    assert q[1, 0, 0] == 2.0 and np.count_nonzero(q) == 2
    # s' = s, a' = a: Q += alpha (r + (gamma - 1) Q)
    td = sarsa_update(q, (0, 1), 2, -2.0, (0, 1), 2, alpha=0.1, gamma=0.9)
    assert td == pytest.approx(-2.0 - 0.1 * 1.9)
    assert q[0, 1, 2] == pytest.approx(1.9 + 0.1 * (-2.0 - 0.19))


def test_epsilon_greedy():
    rng = np.random.default_rng(0)
    row = np.array([0.0, 3.0, 1.0, 3.0])
    picks = [epsilon_greedy(row, 0.0, rng) for _ in range(200)]
    assert set(picks) == {1, 3}  # greedy, ties broken at random
    row2 = np.array([0.0, 5.0, 1.0])
    assert all(epsilon_greedy(row2, 0.0, rng) == 1 for _ in range(50))
    picks = [epsilon_greedy(row2, 1.0, rng) for _ in range(300)]
    assert set(picks) == {0, 1, 2}  # always exploring
    a = [epsilon_greedy(row, 0.3, np.random.default_rng(5)) for _ in range(3)]
    b = [epsilon_greedy(row, 0.3, np.random.default_rng(5)) for _ in range(3)]
    assert a == b  # seeded


def test_actions_and_floor():
    o = SarsaOptions()
    assert len(o.actions) == 15
    assert o.actions[0] == (-3.0, -0.2) and o.actions[7] == (0.0, 0.0)
    assert {dk for dk, _ in o.actions} == {-3.0, -1.0, 0.0, 1.0, 3.0}
    assert {dt for _, dt in o.actions} == {-0.2, 0.0, 0.2}
    assert apply_action(5.0, 5.0, (3.0, 0.2), 0.1, 0.1) == (8.0, 5.2)
    assert apply_action(2.0, 0.2, (-3.0, -0.2), 0.1, 0.1) == (0.1, 0.1)  # both floored
    assert apply_action(0.1, 0.1, (-1.0, -0.2), 0.1, 0.1) == (0.1, 0.1)
    assert apply_action(0.1, 0.1, (1.0, 0.2), 0.1, 0.1) == (1.1, pytest.approx(0.3))
    # repeated +0.2 steps stay clean (no float drift)
    tau = 5.0
    for _ in range(10):
        _, tau = apply_action(5.0, tau, (0.0, 0.2), 0.1, 0.1)
    assert tau == 7.0


# ---------------------------------------------------------------------------------------
# the agent loop over a cheap fake environment; resume
# ---------------------------------------------------------------------------------------

TARGET = {"phi": (11.0, 6.2), "theta": (2.0, 4.0), "psi": (8.0, 5.0)}


def fake_env(gains, seed):
    """MAEs growing with the distance of (k1, tau) from a per-channel optimum."""
    out = {}
    for c, rate in sarsa.RATE_OF.items():
        dk = gains[f"k1_{c}"] - TARGET[c][0]
        dt = gains[f"tau_{c}"] - TARGET[c][1]
        out[c] = 0.05 + 0.004 * abs(dk) + 0.02 * abs(dt)
        out[rate] = 0.2 + 0.01 * dk * dk + 0.05 * dt * dt
    if gains["k1_theta"] > 20:
        return "simulation failed: too stiff"  # a failure path too
    return out


def fake_baseline():
    gains = {k: 5.0 for k in sarsa.gain_names()}
    return Baseline(gains=gains, mae=fake_env(gains, 0))


def test_agent_runs_and_improves_on_fake_env(tmp_path):
    o = SarsaOptions(episodes=60, seed=3)
    b = fake_baseline()
    st = run_agent(tmp_path, o, b, 0, fake_env)
    assert st.episode == 60 and len(st.log) == 60
    assert st.best["total"] < sarsa.total(b.S)
    assert sarsa.qualifies(st.best["S"], b.S)
    assert all(st.log[i]["episode"] == i + 1 for i in range(60))
    for e in st.log:
        for c in CHANNELS:
            assert e["gains"][f"k1_{c}"] >= o.k1_floor and e["gains"][f"tau_{c}"] >= o.tau_floor
            if e["failed"] is None:
                assert e["reward"][c] == reward(b.S[c], e["S"][c])
            else:
                assert e["reward"][c] == -2
    files = sorted(p.name for p in (tmp_path / "agents").iterdir())
    assert files == ["agent-00-best.json", "agent-00.json"]  # no temporary files left


def test_failed_flight_reverts_parameters(tmp_path):
    o = SarsaOptions(episodes=1, seed=0)
    b = fake_baseline()
    st = sarsa.new_agent(o, 0, b)
    st.action = {"phi": 7, "theta": 14, "psi": 7}  # theta: (+3, +0.2)
    st.gains["k1_theta"] = 19.0
    before = dict(st.gains), dict(st.state)
    e = sarsa.agent_step(st, o, b, fake_env)
    assert e["failed"] and e["reward"] == {c: -2 for c in CHANNELS}
    assert st.gains == before[0] and st.state == before[1]
    assert e["gains"]["k1_theta"] == 22.0 and not e["qualifies"]


def test_state_round_trips_through_json():
    o = SarsaOptions(seed=11)
    b = fake_baseline()
    st = sarsa.new_agent(o, 2, b)
    for _ in range(5):
        sarsa.agent_step(st, o, b, fake_env)
    st2 = AgentState.from_json(json.loads(json.dumps(st.to_json())))
    assert st2.to_json() == json.loads(json.dumps(st.to_json()))
    for c in CHANNELS:
        np.testing.assert_array_equal(st.q[c], st2.q[c])
        assert st.rng[c].random() == st2.rng[c].random()  # same generator state


def test_resume_gives_the_same_q_tables(tmp_path):
    o = SarsaOptions(episodes=40, seed=7, epsilon=0.5)
    b = fake_baseline()
    full = run_agent(tmp_path / "full", o, b, 1, fake_env)
    # interrupted after 13 episodes, then resumed twice from the files alone
    part = tmp_path / "part"
    run_agent(part, o, b, 1, fake_env, stop_after=13)
    assert sarsa.load_agent(part, 1).episode == 13
    run_agent(part, o, b, 1, fake_env, episodes=25)
    resumed = run_agent(part, o, b, 1, fake_env)
    assert resumed.episode == 40
    for c in CHANNELS:
        np.testing.assert_array_equal(full.q[c], resumed.q[c])
    assert full.to_json() == resumed.to_json()
    # the files on disk agree as well
    a = (tmp_path / "full" / "agents" / "agent-01.json").read_text()
    assert a == (part / "agents" / "agent-01.json").read_text()


def test_agents_have_their_own_seeds():
    o = SarsaOptions(seed=100)
    b = fake_baseline()
    a0, a1 = sarsa.new_agent(o, 0, b), sarsa.new_agent(o, 1, b)
    assert (a0.seed, a1.seed) == (100, 101)
    for _ in range(10):
        sarsa.agent_step(a0, o, b, fake_env)
        sarsa.agent_step(a1, o, b, fake_env)
    assert [e["gains"] for e in a0.log] != [e["gains"] for e in a1.log]


# ---------------------------------------------------------------------------------------
# final choice
# ---------------------------------------------------------------------------------------


def _cand(name, phi, theta, psi):
    return {"name": name, "gains": {}, "S": {"phi": phi, "theta": theta, "psi": psi}}


def test_final_choice_never_worsens_a_channel():
    orig = _cand("orig", 1.0, 1.0, 1.0)
    cands = [
        _cand("low total, psi worse", 0.1, 0.1, 1.01),
        _cand("all better", 0.9, 0.8, 0.99),
        _cand("better total, all no worse", 0.5, 1.0, 1.0),  # equality allowed
        {"name": "failed", "gains": {}, "S": None},
        _cand("nan", math.nan, 0.1, 0.1),
    ]
    best = final_choice(orig, cands)
    assert best["name"] == "better total, all no worse"
    for c in CHANNELS:
        assert best["S"][c] <= orig["S"][c]


def test_final_choice_keeps_the_original_when_nothing_qualifies():
    orig = _cand("orig", 1.0, 1.0, 1.0)
    assert final_choice(orig, [_cand("a", 0.1, 2.0, 0.1), _cand("b", 1.0, 1.0, 1.0)]) is orig
    assert final_choice(orig, []) is orig


def test_final_choice_random_property():
    rng = np.random.default_rng(1)
    for _ in range(50):
        orig = _cand("orig", *rng.uniform(0.5, 1.5, 3))
        cands = [_cand(str(i), *rng.uniform(0.3, 1.7, 3)) for i in range(30)]
        best = final_choice(orig, cands)
        for c in CHANNELS:
            assert best["S"][c] <= orig["S"][c]
        ok = [x for x in cands if sarsa.qualifies(x["S"], orig["S"])]
        assert sarsa.total(best["S"]) == min([sarsa.total(orig["S"])]
                                             + [sarsa.total(x["S"]) for x in ok])


def test_atomic_write_leaves_no_temporary(tmp_path):
    p = tmp_path / "x" / "a.json"
    sarsa.atomic_write_json(p, {"a": 1})
    sarsa.atomic_write_json(p, {"a": 2})
    assert json.loads(p.read_text()) == {"a": 2}
    assert [q.name for q in p.parent.iterdir()] == ["a.json"]
