"""QuadrotorPlant and Trajectory FMUs alone, through fmpy, in a subprocess
(docs/tools.md, Shared interpreter).

Inputs go in, outputs are compared with the pure-Python law run in this
process on the same inputs (the subprocess never imports quadfmu, so the FMU
runs its bundled code).
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from fmu_base.slave import StepError
from plant_fmu.dynamics import PlantParams, QuadrotorPlantLaw
from plant_fmu.trajectory import TrajectoryLaw, TrajectoryParams
from tests.conftest import drive

M, G, B, L, K = 1.5, 9.81, 1.105e-5, 0.225, 1.489e-7
LEVEL = {"phi0": 0.0, "theta0": 0.0, "psi0": 0.0, "d1x_amp": 0.0, "d1y_amp": 0.0,
         "d1z_amp": 0.0}
IN = ["T", "Mx", "My", "Mz"]


def run_plant(built_fmus, tmp_path, params, inputs, h=1e-3, **extra):
    job = {"params": params, "inputs": np.asarray(inputs).tolist(), "input_names": IN, "h": h,
           **extra}
    res = drive(built_fmus["QuadrotorPlant"], job, tmp_path)
    assert res["foreign"] == {}, f"bundled packages loaded from outside the FMU: {res['foreign']}"
    return res


def col(res, name):
    return res["y"][:, res["outputs"].index(name)]


def assert_clean(res):
    """Every FMI call returned OK and the FMU logged no warning or error."""
    assert res["failure"] is None, res["failure"]
    assert [c for c in res["calls"] if c[1] != "OK"] == [], res["calls"]
    assert [m for m in res["messages"] if m[0] != "OK"] == [], res["messages"]
    assert int(res["status"]) == 0


def assert_fails_in_do_step(res, step, h, reason, logged_in=("fmi2DoStep",)):
    """The run stopped at the doStep of ``step`` (t = step*h) with fmi2Discard, every
    earlier call returned OK, the instance was then terminated (allowed after Discard),
    and the FMU logged ``reason`` as an error during each call of ``logged_in``.

    Returns the logged error messages.
    """
    t = step * h
    assert int(res["status"]) == 1
    assert res["failure"] == {"call": "fmi2DoStep", "status": "Discard", "time": t,
                              "step": step}, res["failure"]
    assert res["counts"]["fmi2DoStep"] == step + 1  # no call after the failed one ...
    assert res["calls"][-2:] == [("fmi2DoStep", "Discard", t), ("fmi2Terminate", "OK", None)]
    assert [c for c in res["calls"][:-2] if c[1] != "OK"] == [], res["calls"]
    assert res["counts"]["fmi2FreeInstance"] == 1  # ... but terminate and free
    assert res["y"].shape[0] == step + 1  # outputs at t0 and after each completed step
    errors = [m for m in res["messages"] if m[0] != "OK"]
    assert [(m[0], m[3]) for m in errors] == [("Error", c) for c in logged_in], errors
    assert all(m[4] == (t if m[3] == "fmi2DoStep" else 0.0) for m in errors), errors
    for m in errors:
        assert reason in m[2], (reason, m[2])
    return [m[2] for m in errors]


def test_hover_stays_put(built_fmus, tmp_path):
    n = 10_000  # 10 s at 1 ms
    res = run_plant(built_fmus, tmp_path, LEVEL, [[M * G, 0, 0, 0]] * n)
    assert_clean(res)
    assert res["counts"]["fmi2DoStep"] == n
    for a, a0 in (("x", 0.45), ("y", 0.05), ("z", 0.45)):
        assert_allclose(col(res, a), a0, rtol=0, atol=1e-9)


def test_free_fall(built_fmus, tmp_path):
    n, h = 2000, 1e-3
    params = dict(LEVEL, Dx=0.0, Dy=0.0, Dz=0.0, z0=100.0)
    res = run_plant(built_fmus, tmp_path, params, [[0, 0, 0, 0]] * n, h=h)
    t = np.arange(n + 1) * h
    assert_allclose(col(res, "z"), 100.0 - G * t**2 / 2, rtol=0, atol=1e-9)
    assert_allclose(col(res, "vz"), -G * t, rtol=0, atol=1e-9)


def test_yaw_torque_gives_psi_ddot(built_fmus, tmp_path):
    n, h, mz = 500, 1e-3, 0.01
    res = run_plant(built_fmus, tmp_path, LEVEL, [[M * G, 0, 0, mz]] * n, h=h)
    t = np.arange(n + 1) * h
    jz = 3.175e-2
    assert_allclose(col(res, "r"), mz / jz * t, rtol=1e-9, atol=1e-12)
    assert_allclose(col(res, "psi"), mz / jz * t**2 / 2, rtol=1e-9, atol=1e-12)
    assert_allclose(col(res, "Mz_act")[1:], mz, rtol=1e-9)


@pytest.mark.parametrize(
    "torque, faster, slower",
    [((0.05, 0, 0), 4, 2),  # +Mx: left rotor (4, +y) up, right (2, -y) down
     ((0, 0.05, 0), 1, 3),  # +My: rear rotor (1, -x) up, front (3, +x) down
     ((0, 0, 0.005), 2, 1)],  # +Mz: CW rotors (2, 4) up, CCW (1, 3) down
)
def test_rotor_moment_signs(built_fmus, tmp_path, torque, faster, slower):
    res = run_plant(built_fmus, tmp_path, LEVEL, [[M * G, *torque]] * 3)
    w = {i: col(res, f"w{i}")[-1] for i in range(1, 5)}
    assert w[faster] > w[slower]
    # the moment each rotor makes, from the rotor speeds the FMU reports
    w2 = np.array([w[i] ** 2 for i in range(1, 5)])
    mx, my, mz = L * B * (-w2[1] + w2[3]), L * B * (w2[0] - w2[2]), -K * (w2[0] - w2[1] + w2[2]
                                                                         - w2[3])
    assert_allclose([mx, my, mz], torque, rtol=1e-9, atol=1e-12)


def test_saturation(built_fmus, tmp_path):
    res = run_plant(built_fmus, tmp_path, LEVEL, [[100.0, 0, 0, 0]] * 2)
    assert col(res, "saturated")[-1] == 1.0
    assert_allclose(col(res, "T_act")[-1], 4 * B * 1000.0**2, rtol=1e-12)
    assert_allclose(col(res, "w1")[-1], 1000.0, rtol=1e-12)
    ok = run_plant(built_fmus, tmp_path, LEVEL, [[M * G, 0, 0, 0]] * 2)
    assert col(ok, "saturated")[-1] == 0.0


def test_world_velocity_is_scipy_rotation_of_body_velocity(built_fmus, tmp_path):
    ang = dict(phi0=0.3, theta0=-0.2, psi0=1.1, u0=1.0, v0=-0.5, w0=0.25)
    res = run_plant(built_fmus, tmp_path, dict(LEVEL, **ang), [[M * G, 0, 0, 0]])
    rot = Rotation.from_euler("ZYX", [1.1, -0.2, 0.3]).as_matrix()
    v0 = rot @ np.array([1.0, -0.5, 0.25])
    assert_allclose([col(res, a)[0] for a in ("vx", "vy", "vz")], v0, rtol=0, atol=1e-14)


def _inputs(n, seed=1):
    rng = np.random.default_rng(seed)
    base = np.array([M * G, 0.0, 0.0, 0.0])
    return base + rng.normal(0, [1.0, 0.01, 0.01, 0.002], size=(n, 4))


def test_fmu_equals_pure_law(built_fmus, tmp_path):
    """Paper defaults plus noise and a non-default mass: FMU == law to 1e-12."""
    params = {"m": 1.6, "noise_std": 0.005, "noise_std_rate": 0.01, "seed": 7, "Dz": 0.05}
    u = _inputs(400)
    res = run_plant(built_fmus, tmp_path, params, u)
    law = QuadrotorPlantLaw(PlantParams(**params))
    ref = [law.initial_outputs(0.0)] + [law.step(k * 1e-3, 1e-3, list(u[k])) for k in range(400)]
    assert res["outputs"] == list(QuadrotorPlantLaw.OUTPUTS)
    assert_allclose(res["y"], np.asarray(ref), rtol=1e-12, atol=1e-12)


def test_fmu_disturbance_inputs_equal_pure_law(built_fmus, tmp_path):
    """The six disturbance inputs set through FMI (docs/ports.md): FMU == law to 1e-12,
    and they move the flight (world force and body torque, held over each step)."""
    params = {"noise_std": 0.005, "seed": 5, "psi0": 0.8}
    rng = np.random.default_rng(9)
    u = np.hstack([_inputs(300, 4), rng.normal(0, [0.5, 0.5, 0.5, 0.002, 0.002, 0.002],
                                              size=(300, 6))])
    names = [*IN, "Fd_x", "Fd_y", "Fd_z", "Md_x", "Md_y", "Md_z"]
    job = {"params": params, "inputs": u.tolist(), "input_names": names, "h": 1e-3}
    res = drive(built_fmus["QuadrotorPlant"], job, tmp_path)
    assert_clean(res)
    law = QuadrotorPlantLaw(PlantParams(**params))
    ref = [law.initial_outputs(0.0)] + [law.step(k * 1e-3, 1e-3, list(u[k])) for k in range(300)]
    assert_allclose(res["y"], np.asarray(ref), rtol=1e-12, atol=1e-12)
    (tmp_path / "calm").mkdir()
    calm = run_plant(built_fmus, tmp_path / "calm", params, u[:, :4])
    assert np.abs(col(res, "x")[-1] - col(calm, "x")[-1]) > 2e-4  # measured 7e-4 m


def test_state_save_restore_continues_identically(built_fmus, tmp_path):
    params = {"noise_std": 0.005, "noise_std_rate": 0.01, "seed": 3}
    res = run_plant(built_fmus, tmp_path, params, _inputs(200, 2), save_at=50, restore=True)
    assert res["y_replay"].shape == (150, len(res["outputs"]))
    assert np.array_equal(res["y_replay"], res["y"][51:])


def test_exploding_state_fails_with_logged_reason(built_fmus, tmp_path):
    """A pitch torque held until |theta| reaches 1.4 rad: the doStep of the step that
    crosses it returns Discard, naming the variable, its value and the time."""
    u = [M * G, 0, 0.5, 0]
    n, h = 3000, 1e-3
    law = QuadrotorPlantLaw(PlantParams(**LEVEL))
    ref = [law.initial_outputs(0.0)]
    for k in range(n):  # the same flight in this process: where must it stop?
        try:
            ref.append(law.step(k * h, h, u))
        except StepError:
            fail_at = k
            break
    else:
        pytest.fail("the law never failed: the test cannot tell")
    assert 100 < fail_at < n - 100
    res = run_plant(built_fmus, tmp_path, LEVEL, [u] * n, h=h)
    (msg,) = assert_fails_in_do_step(res, fail_at, h, "state theta=")
    assert msg.startswith(f"QuadrotorPlant (driver): t={fail_at * h:.6g}: "), msg
    assert re.search(r"theta=(1\.4\d+) rad reached \|theta\| >= 1\.4 rad at "
                     rf"t={(fail_at + 1) * h:.6g} s", msg), msg
    # the rows before the failure are the law's
    assert_allclose(res["y"], np.asarray(ref), rtol=1e-12, atol=1e-12)


def test_bad_parameter_is_reported_not_crashed(built_fmus, tmp_path):
    """exitInitializationMode returns OK and logs the reason at once; the first doStep
    returns Discard with the same reason."""
    res = run_plant(built_fmus, tmp_path, {"m": -1.0}, [[M * G, 0, 0, 0]] * 2)
    assert res["calls"] == [
        ("fmi2SetupExperiment", "OK", 0.0),
        ("fmi2SetReal", "OK", 0.0),  # m = -1 is accepted as a value ...
        ("fmi2EnterInitializationMode", "OK", 0.0),
        ("fmi2ExitInitializationMode", "OK", 0.0),  # ... refused here, but OK
        ("fmi2GetReal", "OK", 0.0),
        ("fmi2DoStep", "Discard", 0.0),  # the first doStep reports it
        ("fmi2Terminate", "OK", None),
    ]
    at_exit, at_step = assert_fails_in_do_step(
        res, 0, 1e-3, "initialisation failed: ValueError: parameter m=-1.0 is invalid: "
        "it must be finite and > 0",
        logged_in=("fmi2ExitInitializationMode", "fmi2DoStep"))
    assert at_exit == at_step


def test_nan_input_is_reported(built_fmus, tmp_path):
    res = run_plant(built_fmus, tmp_path, LEVEL, [[M * G, 0, 0, 0], [np.nan, 0, 0, 0]])
    (msg,) = assert_fails_in_do_step(res, 1, 1e-3, "input T is not finite")
    assert msg == ("QuadrotorPlant (driver): t=0.001: input T is not finite "
                   "([nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])")


@pytest.mark.parametrize("shape", [0, 1, 2, 3, 4])
def test_trajectory_fmu_equals_law(built_fmus, tmp_path, shape):
    params = {"shape": shape, "period": 30.0, "radius": 0.7}
    n, h = 300, 0.01
    res = drive(built_fmus["Trajectory"], {"params": params, "h": h, "n_steps": n}, tmp_path)
    assert res["foreign"] == {}
    assert_clean(res)
    law = TrajectoryLaw(TrajectoryParams(**params))
    ref = [law.initial_outputs(0.0)] + [law.step(k * h, h, ()) for k in range(n)]
    assert_allclose(res["y"], np.asarray(ref), rtol=1e-13, atol=1e-13)
