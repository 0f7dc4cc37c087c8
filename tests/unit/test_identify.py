"""Algorithm 1's regression, stopping rule and loop, without FMI (docs/experiments.md,
Identification; docs/timing.md, The record)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator.study import identify as idf
from orchestrator.study.metrics import Roles

H = 1e-3
STATES = ("phi", "theta", "psi", "p", "q", "r")

# a known model dx4 = F1 x_l + G u: G NOT symmetric, F1 non-zero (damped, coupled)
G_TRUE = np.array([[57.3, 4.0, -2.5],
                   [-1.5, 55.0, 3.0],
                   [0.7, -6.0, 31.5]])
F1_TRUE = np.array([[-25.0, 3.0, 0.5, -5.0, 0.8, -0.3],
                    [1.5, -20.0, -0.7, 0.4, -6.0, 0.9],
                    [-0.6, 2.0, -16.0, 0.2, -0.5, -4.0]])


def simulate(F1=F1_TRUE, G=G_TRUE, n=4000, seed=0, plant="plant", saturated_rows=()):
    """A record laid out like the master's: forward Euler of x' = [x4, F1 x_l + G u].

    The input switches sign like the MFISMC's sign term (random +-0.05 N m per axis,
    held over each step); row k holds the states at t_k and the input applied over
    [t_k, t_{k+1}); the last row's interval columns are NaN (docs/timing.md, The record).
    """
    rng = np.random.default_rng(seed)
    x = np.zeros((n + 1, 6))
    x[0] = [0.1, -0.05, 0.02, 0.0, 0.1, -0.1]
    u = np.full((n + 1, 3), np.nan)
    u[:n] = 0.05 * np.sign(rng.standard_normal((n, 3)))
    for k in range(n):
        xd = np.concatenate([x[k, 3:], F1 @ x[k] + G @ u[k]])
        x[k + 1] = x[k] + H * xd
    sat = np.zeros(n + 1)
    sat[-1] = np.nan
    sat[list(saturated_rows)] = 1.0
    names = (["time"] + [f"{plant}.{s}" for s in STATES] + [f"{plant}.{s}_m" for s in STATES]
             + [f"{plant}.M{a}_act" for a in "xyz"] + [f"{plant}.saturated"])
    rec = np.zeros(n + 1, dtype=[(c, float) for c in names])
    rec["time"] = np.arange(n + 1) * H
    for i, s in enumerate(STATES):
        rec[f"{plant}.{s}"] = x[:, i]
        rec[f"{plant}.{s}_m"] = x[:, i]
    for i, a in enumerate("xyz"):
        rec[f"{plant}.M{a}_act"] = u[:, i]
    rec[f"{plant}.saturated"] = sat
    return rec


# -- regressors / least squares ------------------------------------------------------------
def test_recovers_nonsymmetric_G_and_F1_from_forward_differences():
    rec = simulate()
    s = idf.regressors(rec)
    assert s.Z.shape == (4000, 9) and s.xdot.shape == (4000, 3)
    assert s.n_candidates == 4000 and s.n_saturated == 0 and s.n_nonfinite == 0
    F1, G = idf.least_squares(s.Z, s.xdot)
    assert F1.shape == (3, 6) and G.shape == (3, 3)
    assert_allclose(G, G_TRUE, rtol=0, atol=1e-9 * np.abs(G_TRUE).max())
    assert_allclose(F1, F1_TRUE, rtol=0, atol=1e-9 * np.abs(F1_TRUE).max())


def test_row_alignment_pairs_row_k_torque_with_the_next_rate():
    rec = simulate(n=50)
    s = idf.regressors(rec)
    k = 17
    assert_allclose(s.Z[k, :6], [rec[f"plant.{c}_m"][k] for c in STATES])
    assert_allclose(s.Z[k, 6:], [rec[f"plant.M{a}_act"][k] for a in "xyz"])
    expect = [(rec[f"plant.{c}_m"][k + 1] - rec[f"plant.{c}_m"][k]) / H for c in ("p", "q", "r")]
    assert_allclose(s.xdot[k], expect)


def test_transpose_G_column_is_the_response_to_one_input():
    # only Mx excites: dx4 = [a, b, c] * Mx, so G[:, 0] = [a, b, c] and G[0, :] = [a, 0, 0]
    rng = np.random.default_rng(3)
    n = 200
    Z = rng.standard_normal((n, 9))
    col = np.array([2.0, -3.0, 5.0])
    xdot = np.outer(Z[:, 6], col)
    F1, G = idf.least_squares(Z, xdot)
    assert_allclose(G[:, 0], col, atol=1e-12)
    assert_allclose(G[0, 1:], 0.0, atol=1e-12)
    assert_allclose(F1, 0.0, atol=1e-12)
    # and F1: dx4 = [1, 0, 0] * theta  -> F1[0, 1] = 1 only
    xdot = np.outer(Z[:, 1], [1.0, 0.0, 0.0])
    F1, G = idf.least_squares(Z, xdot)
    expect = np.zeros((3, 6))
    expect[0, 1] = 1.0
    assert_allclose(F1, expect, atol=1e-12)
    assert_allclose(G, 0.0, atol=1e-12)


def test_saturated_rows_are_dropped():
    bad = list(range(100, 160)) + [999, 2500]
    rec = simulate(saturated_rows=bad)
    # corrupt the applied torque of the saturated steps: kept, they would bias G
    for a in "xyz":
        rec[f"plant.M{a}_act"][bad] = 10.0
    s = idf.regressors(rec)
    assert s.n_saturated == len(bad) and s.n == 4000 - len(bad)
    F1, G = idf.least_squares(s.Z, s.xdot)
    assert_allclose(G, G_TRUE, rtol=0, atol=1e-9 * np.abs(G_TRUE).max())
    assert_allclose(F1, F1_TRUE, rtol=0, atol=1e-9 * np.abs(F1_TRUE).max())


def test_nonfinite_rows_dropped_and_other_plant_name():
    rec = simulate(n=500, plant="quad")
    rec["quad.q_m"][40] = np.nan  # row 40 and the difference into it (row 39) go
    s = idf.regressors(rec, Roles(plant="quad"))
    assert s.n_nonfinite == 2 and s.n == 498
    with pytest.raises(KeyError, match="plant.phi_m"):
        idf.regressors(rec)


def test_least_squares_validation():
    Z = np.ones((20, 9))
    with pytest.raises(ValueError, match="rank"):
        idf.least_squares(Z, np.ones((20, 3)))
    with pytest.raises(ValueError, match="N x 9"):
        idf.least_squares(np.ones((20, 8)), np.ones((20, 3)))
    with pytest.raises(ValueError, match="at least 9 samples"):
        idf.least_squares(np.eye(9)[:5], np.ones((5, 3)))


# -- stopping rule, checks -----------------------------------------------------------------
def test_relative_change_hand_computed():
    F1 = np.zeros((3, 6))
    G = np.zeros((3, 3))
    F1[0, 0], G[2, 2] = 3.0, 4.0  # ||[F1 G]|| = 5
    prev_F1 = F1.copy()
    prev_F1[0, 0] = 2.0  # difference 1
    assert idf.relative_change((prev_F1, G), (F1, G)) == pytest.approx(0.2, rel=1e-15)
    # divided by the NEW norm: ||diff|| = 1, ||new|| = 4 here
    assert idf.relative_change((F1, G), (prev_F1 * 0, G)) == pytest.approx(3 / 4)
    # a 3 x 9 [F1 G] works too
    assert idf.relative_change(np.hstack([prev_F1, G]), np.hstack([F1, G])) == pytest.approx(0.2)
    assert idf.relative_change((F1, G), (F1, G)) == 0.0
    with pytest.raises(ValueError, match="zero"):
        idf.relative_change((F1, G), (F1 * 0, G * 0))


def test_check_G_refuses_ill_conditioned_naming_iteration():
    assert idf.check_G(np.diag([57.3, 57.3, 31.5]), 3) == pytest.approx(57.3 / 31.5)
    with pytest.raises(idf.IdentificationError, match=r"iteration 4: G from iteration 3 .*1e\+06"):
        idf.check_G(np.diag([1.0, 1.0, 1e-7]), 4)
    with pytest.raises(idf.IdentificationError, match="not finite"):
        idf.check_G(np.full((3, 3), np.nan), 2)


def test_physics_check():
    J = idf.PAPER_J
    G = np.diag(1 / np.asarray(J)) * np.array([1.01, 0.98, 1.0])
    G[0, 1] = 0.02 * G[0, 0]
    ph = idf.physics_check(G, J)
    assert_allclose(ph["reference_diag"], [57.3066, 57.3066, 31.4961], atol=1e-4)
    assert_allclose(ph["diag_rel_error"], [0.01, -0.02, 0.0], atol=1e-12)
    assert ph["max_abs_diag_rel_error"] == pytest.approx(0.02)
    assert ph["max_offdiag_rel"] == pytest.approx(0.02)


def test_options_validation_messages():
    with pytest.raises(ValueError, match=r"t1=-1.*> 0"):
        idf.IdentifyOptions(t1=-1)
    with pytest.raises(ValueError, match="eps=0"):
        idf.IdentifyOptions(eps=0)
    with pytest.raises(ValueError, match="max_iter=0.*integer >= 1"):
        idf.IdentifyOptions(max_iter=0)
    o = idf.IdentifyOptions(params={"plant.Jz": 0.05})
    assert o.params == (("plant.Jz", 0.05),) and o.inertia() == (1.745e-2, 1.745e-2, 0.05)


# -- defaults file ---------------------------------------------------------------------------
def test_defaults_text_round_trips_through_load_defaults(tmp_path):
    from controller_fmu.laws.mfismc import load_defaults

    p = idf.update_defaults(F1_TRUE, G_TRUE, "test source", path=tmp_path / "d.json")
    d = load_defaults(p)
    assert_allclose(d["F1"], F1_TRUE, rtol=0, atol=0)
    assert_allclose(d["G"], G_TRUE, rtol=0, atol=0)
    assert d["source"] == "test source"
    assert [q.name for q in tmp_path.iterdir()] == ["d.json"]  # no temp file left
    with pytest.raises(idf.IdentificationError):
        idf.update_defaults(F1_TRUE, np.zeros((3, 3)), "x", path=tmp_path / "e.json")
    assert not (tmp_path / "e.json").exists()


# -- the loop with a model in place of the master ------------------------------------------
class FakeFlyer:
    """Flights by the synthetic linear model; remembers what it was asked to fly."""

    def __init__(self, G=G_TRUE, saturated_rows=()):
        self.G, self.sat, self.flights = G, saturated_rows, []

    def __call__(self, flight):
        self.flights.append(flight)
        return simulate(G=self.G, n=1000, seed=len(self.flights),
                        saturated_rows=self.sat)


def test_loop_pid_first_then_previous_estimate_and_stops(tmp_path):
    fake = FakeFlyer(saturated_rows=(5, 6))
    lines = []
    res = idf.identify(idf.IdentifyOptions(t1=1.0, max_iter=5), progress=lines.append,
                       fly=fake)
    assert res.converged and res.n_iterations == 1 and len(fake.flights) == 2
    f0, f1 = fake.flights
    assert f0.attitude == "pid" and "attitude.G" not in f0.params and f0.t_end == 1.0
    assert f0.params["plant.noise_std"] == 0.0
    assert f1.attitude == "mfismc"
    assert_allclose(f1.params["attitude.G"], res.iterations[0].G)
    assert_allclose(f1.params["attitude.F1"], res.iterations[0].F1)
    assert res.iterations[0].change is None and res.iterations[1].change < 1e-9
    assert res.iterations[1].n_saturated == 2
    assert len(lines) == 2 and "iteration 1 (mfismc)" in lines[1] and "G diag" in lines[1]

    s = idf.write_outputs(res, tmp_path, "quadfmu identify --test")
    for f in ("iterations.json", "identified.json", "iterations.png", "identify.md"):
        assert (tmp_path / f).is_file(), f
    it = json.loads((tmp_path / "iterations.json").read_text())["iterations"]
    assert [i["iteration"] for i in it] == [0, 1] and it[1]["n_dropped_saturated"] == 2
    ident = json.loads((tmp_path / "identified.json").read_text())
    assert_allclose(ident["G"], G_TRUE, atol=1e-7)
    assert "quadfmu identify --test" in ident["source"] and "converged" in ident["source"]
    assert "vs_defaults" in s and "Converged after 1 iteration" in (
        tmp_path / "identify.md").read_text()


def test_loop_noise_sets_plant_seed_per_experiment():
    fake = FakeFlyer()
    idf.identify(idf.IdentifyOptions(t1=1.0, noise=True, seed=7), progress=None, fly=fake)
    assert [f.params["plant.seed"] for f in fake.flights] == [7, 8]
    assert fake.flights[0].params["plant.noise_std"] == idf.PAPER_NOISE_STD


def test_loop_refuses_ill_conditioned_G_before_flying_it():
    fake = FakeFlyer(G=np.diag([57.3, 57.3, 1e-6]))
    with pytest.raises(idf.IdentificationError, match="iteration 1: G from iteration 0") as e:
        idf.identify(idf.IdentifyOptions(t1=1.0), progress=None, fly=fake)
    assert len(fake.flights) == 1 and len(e.value.iterations) == 1


def test_loop_stops_at_max_iter_without_convergence():
    class Drifting(FakeFlyer):
        def __call__(self, flight):
            self.G = self.G * 1.5  # the estimate keeps moving
            return super().__call__(flight)

    fake = Drifting()
    res = idf.identify(idf.IdentifyOptions(t1=1.0, max_iter=3), progress=None, fly=fake)
    assert not res.converged and res.n_iterations == 3 and len(fake.flights) == 4
    assert all(it.change > 0.1 for it in res.iterations[1:])


def test_cli_verb_writes_defaults_only_with_update_defaults(tmp_path, monkeypatch, capsys):
    """The verb's control flow with the model in place of the master (the real flights:
    tests/claims/test_identify_claims.py). DEFAULTS_FILE points at a temp file, so the
    tracked file is never at stake."""
    from orchestrator import cli

    target = tmp_path / "mfismc_defaults.json"
    target.write_text("untouched")
    monkeypatch.setattr(idf.verb, "DEFAULTS_FILE", target)
    real = idf.identify
    monkeypatch.setattr(idf.verb, "identify",
                        lambda o, stop=None: real(o, progress=None, fly=FakeFlyer()))

    assert cli.main(["identify", "--t1", "1", "--out", str(tmp_path / "a")]) == 0
    assert target.read_text() == "untouched"
    assert (tmp_path / "a" / "identified.json").is_file()

    assert cli.main(["identify", "--t1", "1", "--out", str(tmp_path / "b"),
                     "--update-defaults"]) == 0
    d = json.loads(target.read_text())
    assert_allclose(d["G"], G_TRUE, atol=1e-7)
    assert "--update-defaults" in d["source"] and "--defaults-file" not in d["source"]
    assert "quadfmu build" in capsys.readouterr().err

    # --defaults-file: that file is rewritten instead, and named in the provenance
    other = tmp_path / "copy.json"
    assert cli.main(["identify", "--t1", "1", "--out", str(tmp_path / "d"),
                     "--update-defaults", "--defaults-file", str(other)]) == 0
    assert f"--defaults-file {other}" in json.loads(other.read_text())["source"]
    assert "quadfmu build" not in capsys.readouterr().err  # not the shipped file
    assert cli.main(["identify", "--out", str(tmp_path / "e"),
                     "--defaults-file", str(other)]) == 2
    assert "give --update-defaults too" in capsys.readouterr().err

    assert cli.main(["identify", "--eps", "-1", "--out", str(tmp_path / "c")]) == 2
    assert "eps=-1" in capsys.readouterr().err


def test_cli_verb_update_defaults_refuses_a_run_that_did_not_converge(tmp_path, monkeypatch,
                                                                      capsys):
    from orchestrator import cli

    class Drifting(FakeFlyer):
        def __call__(self, flight):
            self.G = self.G * 1.5
            return super().__call__(flight)

    target = tmp_path / "mfismc_defaults.json"
    target.write_text("untouched")
    monkeypatch.setattr(idf.verb, "DEFAULTS_FILE", target)
    real = idf.identify
    monkeypatch.setattr(idf.verb, "identify",
                        lambda o, stop=None: real(o, progress=None, fly=Drifting()))
    assert cli.main(["identify", "--t1", "1", "--max-iter", "2", "--out", str(tmp_path / "a"),
                     "--update-defaults"]) == 2
    err = capsys.readouterr().err
    assert "--update-defaults: not converged" in err and f"{target} is unchanged" in err
    assert target.read_text() == "untouched"
    assert (tmp_path / "a" / "identified.json").is_file()  # the run's own result is kept
