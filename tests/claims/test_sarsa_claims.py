"""docs/experiments.md, SARSA, measured: the committed tuned gains re-flown.

``quadfmu tune --refly-only`` flies the original MFISMC gains and the committed
``src/controller_fmu/data/mfismc_tuned.json`` once noise-free (T1 = 20 s) and five times
each with measurement noise on fresh seeds, and writes ``summary.json`` and ``tune.md``;
every SARSA figure of the page is read from them.

What the committed file cannot back: the page's "the lowest total among the evaluated
sets that worsen no channel" is a property of the learning run's candidates, and the
committed file records only the six chosen gains (no candidates, no totals, no episode).
Only its necessary part, "worsens no channel" (noise off), is checked here.
"""

from __future__ import annotations

import json

import pytest

from orchestrator.study import tune as sarsa

from .conftest import held_in, quadfmu

#: the figures of this module are stated in docs/experiments.md, Results measured here
assert_rounds_to = held_in("docs/experiments.md")

pytestmark = [pytest.mark.claims, pytest.mark.slow]

#: the page: change of E_l + E_j noise off, and paired change with noise (mean, sd), %
NOISE_OFF = {"phi": "-3.5", "theta": "-5.6", "psi": "-1.4"}
NOISE_ON = {"phi": ("14.4", "2.0"), "theta": ("-6.1", "1.4"), "psi": ("6.6", "0.5")}
#: the page: the paper's changes it quotes
PAPER = {"phi": "-92.97", "theta": "-78.18", "psi": "-0.37"}


@pytest.fixture(scope="module")
def refly(claims_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("tune_refly")
    proc = quadfmu("tune", "--refly-only", "--fmu-dir", claims_fmus, "--out", out,
                   "--workers", "2", timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return {"summary": json.loads((out / "summary.json").read_text(encoding="utf-8")),
            "md": (out / "tune.md").read_text(encoding="utf-8"),
            "tuned": json.loads((out / "tuned.json").read_text(encoding="utf-8")),
            "stdout": proc.stdout}


def test_reflies_the_committed_gains(refly):
    committed = json.loads(sarsa.TUNED_PATH.read_text(encoding="utf-8"))
    assert sorted(committed) == sorted(sarsa.gain_names())  # the file holds only the gains
    assert refly["tuned"] == committed
    assert refly["summary"]["tuned"]["gains"] == committed
    assert "the committed tuned gains" in refly["summary"]["chosen_from"]


@pytest.mark.parametrize("c", sarsa.CHANNELS)
def test_change_of_el_plus_ej_noise_off(refly, c):
    s = refly["summary"]
    ej = sarsa.RATE_OF[c]
    for k in ("original", "tuned"):  # S is E_l + E_j of the written MAEs
        assert s[k]["S"][c] == pytest.approx(s[k]["mae"][c] + s[k]["mae"][ej], rel=1e-12)
    assert_rounds_to(s["reduction"][c], NOISE_OFF[c], f"change of E_l + E_j, {c}/{ej} [%]")
    assert f"| {c}/{ej} |" in refly["md"] and f"{s['reduction'][c]:+.2f} %" in refly["md"]


def test_paper_changes_are_quoted_by_the_verb(refly):
    s = refly["summary"]
    for c in sarsa.CHANNELS:
        assert_rounds_to(s["paper_reduction"][c], PAPER[c], f"the paper's change, {c}")
        row = next(ln for ln in refly["md"].splitlines() if ln.startswith(f"| {c}/"))
        assert row.rstrip().endswith(f"| {PAPER[c]} % |"), row
        assert f"paper {PAPER[c]} %" in refly["stdout"]


def test_noise_on_five_fresh_seeds(refly):
    nz = refly["summary"]["noise"]
    assert len(nz["seeds"]) == 5 and len(set(nz["seeds"])) == 5
    assert nz["original"]["n"] == nz["tuned"]["n"] == 5
    assert nz["original"]["failed"] == nz["tuned"]["failed"] == 0
    # fresh: none is a seed a learning episode uses (2 agents × 180 episodes and the
    # original's flight, seed 2024)
    opts = sarsa.SarsaOptions()
    learned = {sarsa.episode_seed(opts.seed + i, e) for i in range(opts.agents)
               for e in range(opts.episodes + 1)}
    assert not learned & set(nz["seeds"])


@pytest.mark.parametrize("c", sarsa.CHANNELS)
def test_paired_change_with_noise(refly, c):
    pr = refly["summary"]["noise"]["paired_change"][c]
    mean, sd = NOISE_ON[c]
    assert_rounds_to(pr["mean"], mean, f"paired change with noise, {c}, mean [%]")
    assert_rounds_to(pr["sd"], sd, f"paired change with noise, {c}, sd [%]")
    assert f"{c} {pr['mean']:+.2f} ± {pr['sd']:.2f} %" in refly["md"]


def test_report_says_the_tuned_set_is_worse_with_noise_in_phi_and_psi(refly):
    assert "the tuned set is WORSE than the original in phi, psi (paired change" in refly["md"]


@pytest.mark.parametrize("c", ("phi", "theta"))
def test_rate_error_dominates(refly, c):
    orig = refly["summary"]["original"]
    share = 100 * orig["mae"][sarsa.RATE_OF[c]] / orig["S"][c]
    assert_rounds_to(share, "95", f"share of E_j in the original E_l + E_j, {c} [%]")
    assert f"{c} {share:.0f} %" in refly["md"]


def test_committed_set_worsens_no_channel(refly):
    s = refly["summary"]
    orig = {"gains": s["original"]["gains"], "S": s["original"]["S"]}
    assert sarsa.qualifies(s["tuned"]["S"], s["original"]["S"])
    assert sarsa.total(s["tuned"]["S"]) < sarsa.total(s["original"]["S"])
    # so final_choice over {original, committed} picks the committed set
    assert sarsa.final_choice(orig, [{"gains": s["tuned"]["gains"], "S": s["tuned"]["S"]}])[
        "gains"] == s["tuned"]["gains"]
