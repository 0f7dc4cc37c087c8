"""The `active` RBF preset earns its place: under a 20 % mass under-estimate it lowers the
RMS error against the same controller with adaptation off (SPEC §4), and learns most of
the missing hover force g·(m/m_nom − 1) = 2.45 m/s²."""

from __future__ import annotations

import numpy as np

from orchestrator import master, metrics
from orchestrator.experiments.common import PAPER_ASSEMBLY

MASS20 = {"position.m_nom": 1.2, "position.preset": 1, "position.seed": 0}


def test_active_network_beats_adaptation_off_under_mass_error(built_fmus):
    fmu_dir = next(iter(built_fmus.values())).parent
    runs = {}
    for adapt in (0, 1):
        rec = master.run(PAPER_ASSEMBLY, params={**MASS20, "position.adapt": adapt},
                         t_end=20.0, fmu_dir=fmu_dir)
        runs[adapt] = (metrics.compute(rec), rec)
    off, on = runs[0][0], runs[1][0]
    # whole run (the climb from the paper's offset start included): better on every axis
    for a in ("x", "y", "z"):
        assert on[f"rms_e{a}"] < 0.95 * off[f"rms_e{a}"], (a, on[f"rms_e{a}"], off[f"rms_e{a}"])
    # after the climb the frozen controller keeps a steady altitude offset; the network
    # removes most of it
    late_ez = {k: metrics.position_errors(r)["z"][r["time"] >= 5.0] for k, (_, r) in runs.items()}
    rms = {k: float(np.sqrt(np.mean(v**2))) for k, v in late_ez.items()}
    assert rms[1] < 0.25 * rms[0], rms
    rec = runs[1][1]
    late = rec["time"] >= 15.0
    fz = float(np.nanmean(rec["position.Fhat_z"][late]))
    assert 0.6 * 2.4525 < fz < 1.2 * 2.4525, fz
    assert np.all(runs[0][1]["position.Fhat_z"][:-1] == runs[0][1]["position.Fhat_z"][0])
