"""Cross-tool check: our SSP run by libcosim agrees with our master's Jacobi run.

libcosim's fixed-step algorithm is Jacobi (docs/tools.md, libcosimpy 0.0.6), so the
reference is our master with
``ordering="jacobi"`` at the same step. Every FMU has non-default parameters bound in the
SSP (Real and Integer), and the test first shows that each of them changes the plant's
trajectory, so a binding libcosim ignored (it only logs a warning) would fail the
comparison; libcosim's log must not carry such a warning either.

Alignment: libcosim's values read after step j are states at t_j = our record row j, and
the plant's interval outputs (``w1``, ``T_act`` ...) read after step j describe
[t_{j-1}, t_j) = our row j-1.

Why the engines are not bit-identical: libcosim keeps time as integer nanoseconds and calls
``doStep(t, h)`` with ``t = n_k/1e9`` and ``h = n_{k+1}/1e9 - n_k/1e9`` (n_k = k*10^6 ns):
that h differs from our 0.001 by an ulp at almost every step, and ``t + h`` (the time the
trajectory is evaluated at) from ours at about a quarter of them. The trajectory's outputs
differ (by 1e-16) only at those steps (checked below), and the plant integrates over an h
that is an ulp off; the loop carries these to a few 1e-15 after 2 s.

docs/hosts.md, The whole assembly in another tool, states "libcosim ... agrees with our
Jacobi run to 4e-15 on every plant state": every state output (position, angles,
velocities, body rates, and the measured angles and rates) is held at 4.5e-15, the largest value
that still reads 4e-15 (measured worst: 3.77e-15, on q). The outputs computed from the
states carry that further and have their own bounds, about twice the measured worst:
rotor speeds (square roots of the allocation, up to 1000 rad/s) 4.8e-12 rad/s,
applied thrust and torques 6.6e-14.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cosim import master
from orchestrator.cosim.system.load import load_assembly
from orchestrator.cosim.system.ssp_writer import write_ssp

pytestmark = pytest.mark.slow

pytest.importorskip("libcosimpy")

REPO = Path(__file__).resolve().parents[2]
RUNNER = Path(__file__).with_name("libcosim_runner.py")
H, T_END = 1e-3, 2.0
N = round(T_END / H)

#: Non-default parameters, at least one per FMU, Real and Integer.
PARAMS = {
    "trajectory.radius": 0.55,
    "position.seed": 3,
    "position.E_max": 0.45,
    "attitude.k1_phi": 5.5,
    "plant.m": 1.6,
    "plant.noise_std": 1e-3,
    "plant.noise_std_rate": 1e-3,
    "plant.seed": 7,
}

#: docs/hosts.md: "to 4e-15 on every plant state" (4.5e-15 is the largest value reading 4e-15)
STATE_TOL = 4.5e-15

#: Plant outputs by class, with the absolute tolerance (see the module docstring).
CLASSES = {
    "position": (("x", "y", "z"), STATE_TOL),
    "angle": (("phi", "theta", "psi"), STATE_TOL),
    "world velocity": (("vx", "vy", "vz"), STATE_TOL),
    "body velocity": (("u", "v", "w"), STATE_TOL),
    "body rate": (("p", "q", "r"), STATE_TOL),
    "measured": (("phi_m", "theta_m", "psi_m", "p_m", "q_m", "r_m"), STATE_TOL),
    "rotor speed": (("w1", "w2", "w3", "w4"), 1e-11),  # rad/s, w_max = 1000
    "actuation": (("T_act", "Mx_act", "My_act", "Mz_act"), 1.5e-13),  # N, N m
    "saturated": (("saturated",), 0.0),
}
TRAJECTORY = ("xd", "yd", "zd", "psid")


@pytest.fixture(scope="module")
def paper(built_fmus):
    fmu_dir = next(iter(built_fmus.values())).parent
    base = load_assembly(REPO / "assemblies" / "paper.toml", fmu_dir=fmu_dir)
    return base, base.with_parameters(PARAMS).with_experiment(t_end=T_END, step=H)


@pytest.fixture(scope="module")
def libcosim_run(paper, tmp_path_factory):
    """The paper's SSP run by libcosim in a subprocess that never imports quadfmu."""
    tmp = tmp_path_factory.mktemp("libcosim")
    ssp = write_ssp(paper[1], tmp / "paper.ssp")
    plant_outputs = [n for names, _ in CLASSES.values() for n in names]
    job = {"ssp": str(ssp), "step_ns": round(H * 1e9), "n_steps": N,
           "outputs": {"plant": plant_outputs, "trajectory": list(TRAJECTORY)}}
    (tmp / "job.json").write_text(json.dumps(job))
    proc = subprocess.run([sys.executable, "-I", str(RUNNER), str(tmp / "job.json"),
                           str(tmp / "out.npz")], capture_output=True, text=True, cwd=tmp,
                          timeout=300)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"libcosim runner failed ({proc.returncode}):\n{log}"
    with np.load(tmp / "out.npz") as z:
        res = {k: z[k] for k in z.files}
    return ssp, res, log


@pytest.fixture(scope="module")
def ours(libcosim_run):
    """Our master, Jacobi, same step, from the same SSP archive."""
    return master.run(load_assembly(libcosim_run[0]), ordering="jacobi",
                      record=["plant.*", "trajectory.*"])


def test_every_fmu_has_a_parameter_that_matters(paper, ours):
    """Reverting one FMU's bound parameters changes the plant: a binding that libcosim
    ignored would show in the comparison below."""
    base, bound = paper
    short = 0.5
    rows = round(short / H) + 1
    for comp in bound.components:
        mine = {k: v for k, v in PARAMS.items() if k.startswith(comp.name + ".")}
        assert mine, f"no non-default parameter for {comp.name}"
        others = {k: v for k, v in PARAMS.items() if k not in mine}
        rec = master.run(base.with_parameters(others), t_end=short, step=H, ordering="jacobi",
                         record=["plant.x", "plant.y", "plant.z", "plant.phi", "plant.theta",
                                 "plant.psi"])
        diff = max(np.max(np.abs(rec[f"plant.{n}"] - ours[f"plant.{n}"][:rows]))
                   for n in ("x", "y", "z", "phi", "theta", "psi"))
        assert diff > 1e-6, f"{comp.name}'s parameters {sorted(mine)} barely matter ({diff:g})"


def test_libcosim_applied_every_parameter(libcosim_run):
    log = libcosim_run[2]
    assert "SSP parameter set" not in log, f"libcosim ignored a parameter binding:\n{log}"


def test_libcosim_fmus_used_their_own_bundled_code(libcosim_run):
    origins = json.loads(str(libcosim_run[1]["origins"]))
    assert origins["orchestrator"] is None
    for package, origin in origins.items():
        assert origin is None or REPO not in Path(origin).resolve().parents, (package, origin)


def test_libcosim_agrees_with_our_jacobi_run(libcosim_run, ours):
    _, theirs, _ = libcosim_run
    assert np.allclose(theirs["time"], H * np.arange(1, N + 1), rtol=0, atol=1e-12)
    interval = {"w1", "w2", "w3", "w4", "T_act", "Mx_act", "My_act", "Mz_act", "saturated"}
    report, failures = [], []
    for cls, (names, tol) in CLASSES.items():
        worst = (0.0, "", 0)
        for name in names:
            mine = ours[f"plant.{name}"]
            mine = mine[:-1] if name in interval else mine[1:]
            diff = np.abs(mine - theirs[f"plant.{name}"])
            assert np.all(np.isfinite(diff)), f"plant.{name}: NaN in a run"
            j = int(np.argmax(diff))
            if diff[j] >= worst[0]:
                worst = (float(diff[j]), name, j)
            bad = np.flatnonzero(diff > tol)
            if bad.size:
                k = int(bad[0])
                t = (k if name in interval else k + 1) * H
                failures.append(f"plant.{name} first differs at t = {t:.3f} s: libcosim "
                                f"{theirs[f'plant.{name}'][k]!r}, ours {mine[k]!r} (tol {tol:g})")
        report.append(f"{cls:15s} max |diff| {worst[0]:.3g} ({worst[1]} at step {worst[2] + 1})")
    traj = max(float(np.max(np.abs(ours[f"trajectory.{n}"][1:] - theirs[f"trajectory.{n}"])))
               for n in TRAJECTORY)
    report.append(f"{'trajectory':15s} max |diff| {traj:.3g} (time as integer ns in libcosim)")
    # the trajectory differs only where libcosim's t + h differs from ours
    k = np.arange(N)
    t_lc = (k * round(H * 1e9)) / 1e9
    h_lc = ((k + 1) * round(H * 1e9)) / 1e9 - t_lc
    other_time = (t_lc + h_lc) != (k * H + H)
    for n in TRAJECTORY:
        differs = ours[f"trajectory.{n}"][1:] != theirs[f"trajectory.{n}"]
        assert not np.any(differs & ~other_time), f"trajectory.{n} differs at an equal time"
    print("\nlibcosim vs our Jacobi master, 2 s at 1 ms:\n  " + "\n  ".join(report))
    assert not failures, "\n".join(failures + report)
