"""``quadfmu tune`` through the real master and the FMUs built from the working tree (short).

T1 = 2 s, one agent, a few episodes, from deliberately poor reaching gains
(k1 = 0.1, the floor, in every channel; with only k1_phi poor, the coupling makes
the yaw channel worse whenever roll improves and few sets qualify in 12
episodes): the tuned set must beat the start clearly in the roll channel and
worsen no channel; a run resumed from its files must equal an uninterrupted one.
"""

from __future__ import annotations

import hashlib
import json

import pytest

from orchestrator import cli
from orchestrator.cosim import master
from orchestrator.study import tune as sarsa
from orchestrator.study.common import PAPER_ASSEMBLY

T1 = "2"
POOR = ("--set", "attitude.k1_phi=0.1", "--set", "attitude.k1_theta=0.1",
        "--set", "attitude.k1_psi=0.1")


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.exists() else None


def _tune(fmu_dir, out, episodes, *extra):
    return cli.main(["tune", "--t1", T1, "--episodes", str(episodes), "--agents", "1",
                     "--refly", "1", "--seed", "5", *POOR, "--fmu-dir", str(fmu_dir),
                     "--out", str(out), *extra])


@pytest.fixture(scope="module")
def fmu_dir(built_fmus):
    return next(iter(built_fmus.values())).parent


@pytest.fixture(scope="module")
def short_tune(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "run"
    before = _digest(sarsa.TUNED_PATH)
    rc = _tune(fmu_dir, out, 12)
    return rc, out, before


def test_files_written_and_committed_copy_untouched(short_tune):
    rc, out, before = short_tune
    assert rc == 0
    for f in ("config.json", "original.json", "tuned.json", "best.json", "summary.json",
              "tune.md", "learning_curve.png", "fig8_mae.png", "agents/agent-00.json",
              "agents/agent-00-best.json"):
        assert (out / f).is_file(), f
    assert _digest(sarsa.TUNED_PATH) == before  # only --update-defaults writes it
    st = sarsa.load_agent(out, 0)
    assert st.episode == 12 and len(st.log) == 12


def test_poor_roll_gain_improved_and_no_channel_worse(short_tune):
    _, out, _ = short_tune
    s = json.loads((out / "summary.json").read_text())
    assert s["original"]["gains"]["k1_phi"] == 0.1  # the poor start is the original
    assert s["tuned"]["gains"]["k1_phi"] > 0.1
    for c in sarsa.CHANNELS:
        assert s["tuned"]["S"][c] <= s["original"]["S"][c], c
    assert s["tuned"]["S"]["phi"] < s["original"]["S"]["phi"]
    assert s["reduction"]["phi"] < -5.0  # about -21 % when written
    assert s["noise"]["original"]["n"] == 1 and s["noise"]["original"]["failed"] == 0


def test_tuned_json_flies_as_attitude_parameters(short_tune, fmu_dir):
    _, out, _ = short_tune
    tuned = json.loads((out / "tuned.json").read_text())
    assert sorted(tuned) == sorted(sarsa.gain_names())
    s = json.loads((out / "summary.json").read_text())
    params = {f"attitude.{k}": v for k, v in tuned.items()}
    params.update({"plant.noise_std": 0.0, "plant.noise_std_rate": 0.0})
    rec = master.run(PAPER_ASSEMBLY, params=params, t_end=float(T1), fmu_dir=fmu_dir)
    mae = sarsa.mae_degrees(rec)
    for k in sarsa.ERRORS:
        assert mae[k] == pytest.approx(s["tuned"]["mae"][k], rel=1e-12), k


def test_resumed_run_equals_uninterrupted(short_tune, fmu_dir, tmp_path):
    _, out, _ = short_tune
    part = tmp_path / "part"
    assert _tune(fmu_dir, part, 5) == 0
    assert sarsa.load_agent(part, 0).episode == 5
    assert _tune(fmu_dir, part, 12, "--resume") == 0
    full, resumed = sarsa.load_agent(out, 0), sarsa.load_agent(part, 0)
    assert resumed.to_json() == full.to_json()  # Q-tables, generators, log, best
    assert (part / "tuned.json").read_text() == (out / "tuned.json").read_text()
    # a resume with different options is refused
    assert _tune(fmu_dir, part, 12, "--resume", "--alpha", "0.9") == 2


def test_refly_only_reproduces_the_tuning_runs_figures(short_tune, fmu_dir, tmp_path):
    """--refly-only learns nothing: flying the committed (here: this run's) tuned set gives
    the S the tuning run recorded for it, bit for bit."""
    rc, out, _ = short_tune
    assert rc == 0
    tuned = json.loads((out / "tuned.json").read_text())
    learned = json.loads((out / "summary.json").read_text())
    cfg = json.loads((out / "config.json").read_text())
    options = sarsa.SarsaOptions.from_json(cfg["options"])
    s = sarsa.refly_only(tmp_path / "refly", options, cfg["settings"], tuned, workers=1)
    assert s["tuned"]["S"] == learned["tuned"]["S"]
    assert s["original"]["S"] == learned["original"]["S"]
    assert (tmp_path / "refly" / "tune.md").is_file()
