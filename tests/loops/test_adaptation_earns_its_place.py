"""The `active` RBF preset's adaptation does what it is for (a mechanism check, 20 s).

Under a 20 % mass under-estimate (the controller believes 1.2 kg, the plant has 1.5 kg)
hover needs an extra g·(m/m_nom − 1) = 2.4525 m/s² the nominal model does not give.
Seed 0, the paper's scenario for 20 s, adaptation off and on: the frozen network stays
frozen and the controller sags below the reference; the adapting one learns most of
the missing force in F̂_z and removes most of the sag.

The figures of this case in docs/experiments.md (100 s, mean over RBF seeds 0–2:
F̂_z = 2.44 m/s², 100 % of the need, e_z 0.0487 → 0.0286 m) are held by
``tests/claims/test_compare_claims.py`` through ``quadfmu compare --scenario mass-20``;
this test only checks the mechanism, with margins stated against what it measured.
"""

from __future__ import annotations

import numpy as np

from orchestrator.cosim import master
from orchestrator.study import metrics
from orchestrator.study.common import PAPER_ASSEMBLY

M_PLANT, M_NOM, G = 1.5, 1.2, 9.81
NEED = G * (M_PLANT / M_NOM - 1.0)  # 2.4525 m/s²
MASS20 = {"position.m_nom": M_NOM, "plant.m": M_PLANT, "position.preset": 1,
          "position.seed": 0}


def test_active_network_learns_the_missing_hover_force(built_fmus):
    fmu_dir = next(iter(built_fmus.values())).parent
    runs = {}
    for adapt in (0, 1):
        rec = master.run(PAPER_ASSEMBLY, params={**MASS20, "position.adapt": adapt},
                         t_end=20.0, fmu_dir=fmu_dir)
        runs[adapt] = (metrics.compute(rec), rec)
    (off, rec_off), (on, rec_on) = runs[0], runs[1]
    t = rec_on["time"]

    # adaptation off: the network never moves (F̂ is its initial output throughout)
    for a in "xyz":
        f = np.asarray(rec_off[f"position.Fhat_{a}"], float)[:-1]
        assert np.all(f == f[0]), a
    assert np.asarray(rec_off["position.Fhat_z"], float)[0] == 0.0  # active preset: W = 0

    # ... so the frozen controller sags below the reference after the climb
    ez = {k: metrics.position_errors(r)["z"] for k, (_, r) in runs.items()}
    late = t >= 5.0
    assert np.mean(ez[0][late]) > 0.02  # measured 0.039 m (z_d − z > 0: below)

    # adaptation on: F̂_z over the last 5 s carries most of the need, and not more
    # (measured 91.6 % at 20 s; 100 % by 100 s, held by the claims test)
    fz = float(np.nanmean(np.asarray(rec_on["position.Fhat_z"], float)[t >= 15.0]))
    assert 0.85 * NEED < fz < 1.0 * NEED, fz / NEED

    # ... which removes most of the sag: RMS e_z after the climb at least 5× smaller
    # (measured 10×: 0.0040 against 0.0398 m)
    rms = {k: float(np.sqrt(np.mean(v[late] ** 2))) for k, v in ez.items()}
    assert rms[1] < 0.2 * rms[0], rms

    # and the whole run (the climb included) is better on every axis by more than 5 %
    # (measured 13–19 %)
    for a in "xyz":
        assert on[f"rms_e{a}"] < 0.95 * off[f"rms_e{a}"], (a, on[f"rms_e{a}"], off[f"rms_e{a}"])
