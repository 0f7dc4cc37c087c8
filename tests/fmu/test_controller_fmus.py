"""Every controller FMU alone through fmpy (subprocess), inputs in, outputs compared
with the pure law on the same inputs; state save/restore; bad parameters reported."""

from __future__ import annotations

import importlib
import re

import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator.fmubuild.build import FMUS
from orchestrator.fmubuild.catalogue import of_role
from tests.conftest import drive
from tests.fmu.test_plant_fmu import assert_clean, assert_fails_in_do_step

SPECS = {s.name: s for s in FMUS}
#: every controller of the catalogue (a new one is tested here as soon as it is listed)
POSITION = [s.name for s in of_role("position")]
ATTITUDE = [s.name for s in of_role("attitude")]
H = 1e-3


def slave_class(name):
    return getattr(importlib.import_module(SPECS[name].module), name)


def position_inputs(n, seed=0):
    """Circle reference with a perturbed vehicle: the 18 position-controller inputs."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * H
    w = np.pi / 20
    ref = np.column_stack([
        0.5 * np.cos(w * t), 0.5 * np.sin(w * t), 3 - 2 * np.cos(w * t),
        -0.5 * w * np.sin(w * t), 0.5 * w * np.cos(w * t), 2 * w * np.sin(w * t),
        -0.5 * w**2 * np.cos(w * t), -0.5 * w**2 * np.sin(w * t), 2 * w**2 * np.cos(w * t),
        np.sin(w * t), w * np.cos(w * t), -(w**2) * np.sin(w * t),
    ])
    veh = ref[:, [0, 1, 2, 3, 4, 5]] + rng.normal(0, [0.05, 0.05, 0.1, 0.02, 0.02, 0.05],
                                                  size=(n, 6))
    veh[:, :3] += np.array([0.45 - 0.5, 0.05, 0.45 - 1.0])  # the paper's offset start
    return np.column_stack([ref, veh])


def attitude_inputs(n, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * H
    sp = np.column_stack([0.05 * np.sin(3 * t), -0.03 * np.cos(2 * t), np.sin(t / 6),
                          np.cos(t / 6) / 6, -np.sin(t / 6) / 36])
    meas = rng.normal(0, 0.02, size=(n, 6)) + np.array([0.1, 0.1, 0.1, 0, 0, 0])
    return np.column_stack([sp, meas])


#: parameter sets each controller flies against its law (its defaults at least)
CASES = {name: [{}] for name in (*POSITION, *ATTITUDE)} | {
    "PositionASMC": [{}, {"preset": 1, "m_nom": 1.2, "seed": 4}],
    "PositionPID": [{}, {"kp_x": 5.0, "m_nom": 1.3}],
    "PositionBS": [{}, {"c1_z": 4.0}],
    "PositionSMC": [{}, {"tilt_max": 0.3}],
    "AttitudeMFISMC": [{}, {"G[1,2]": 3.0, "F1[2,5]": 0.4, "k1_phi": 7.0}],
    "AttitudePID": [{}, {"kp3_phi": 6.0, "deriv_N": 0.0}],
}


def law_reference(name, params, inputs):
    obj = slave_class(name)(instance_name="ref")
    for k, v in params.items():  # the same parameter path the FMU takes
        var = next(x for x in obj.vars.values() if x.name == k)
        var.setter(v)
    law = obj.make_law(obj.params())
    rows = [list(law.initial_outputs(0.0))]
    for k in range(len(inputs)):
        rows.append(list(law.step(k * H, H, [float(x) for x in inputs[k]])))
    return np.asarray(rows), [v.name for v in obj.OUTPUTS], [v.name for v in obj.INPUTS]


@pytest.mark.parametrize("name,case", [(n, i) for n in CASES for i in range(len(CASES[n]))])
def test_controller_fmu_equals_law(built_fmus, tmp_path, name, case):
    params = CASES[name][case]
    n = 1500
    u = position_inputs(n, case) if name in POSITION else attitude_inputs(n, case)
    ref, outs, ins = law_reference(name, params, u)
    job = {"params": params, "inputs": u.tolist(), "input_names": ins, "h": H,
           "save_at": 700, "restore": True}
    res = drive(built_fmus[name], job, tmp_path)
    assert_clean(res)  # getFMUstate and setFMUstate included
    assert [c[0] for c in res["calls"] if "FMUstate" in c[0]] == ["fmi2GetFMUstate",
                                                                 "fmi2SetFMUstate",
                                                                 "fmi2FreeFMUstate"]
    assert res["foreign"] == {}
    assert res["outputs"] == outs
    assert_allclose(res["y"], ref, rtol=1e-12, atol=1e-12)
    # restored state replays the same outputs bit for bit (RBF weights, TD, integrators)
    assert np.array_equal(res["y_replay"], res["y"][701:])


def test_ports_of_each_role_agree():
    """Every FMU of a role keeps the role's ports (docs/ports.md): swap by file name alone."""
    for group in (POSITION, ATTITUDE):
        ports = {n: ([v.name for v in slave_class(n).INPUTS],
                     [v.name for v in slave_class(n).OUTPUTS]) for n in group}
        ref_in, ref_out = ports[group[0]]
        for n, (ins, outs) in ports.items():
            assert ins == ref_in, n
            assert outs[:3] == ref_out[:3], n


def run_controller(built_fmus, tmp_path, name, params, inputs):
    job = {"params": params, "inputs": np.asarray(inputs).tolist(),
           "input_names": [v.name for v in slave_class(name).INPUTS], "h": H}
    return drive(built_fmus[name], job, tmp_path)


def controller_inputs(name, n):
    return position_inputs(n) if name in POSITION else attitude_inputs(n)


def test_ill_conditioned_G_is_refused_with_a_message(built_fmus, tmp_path):
    """exitInitializationMode returns OK and logs the reason at once; the first doStep
    returns Discard with the same reason."""
    params = {"G[1,1]": 1.0, "G[2,2]": 1.0, "G[3,3]": 1e-7}
    res = run_controller(built_fmus, tmp_path, "AttitudeMFISMC", params, attitude_inputs(3))
    assert [c[:2] for c in res["calls"]] == [
        ("fmi2SetupExperiment", "OK"), ("fmi2SetReal", "OK"), ("fmi2SetReal", "OK"),
        ("fmi2SetReal", "OK"), ("fmi2EnterInitializationMode", "OK"),
        ("fmi2ExitInitializationMode", "OK"), ("fmi2GetReal", "OK"),
        ("fmi2DoStep", "Discard"), ("fmi2Terminate", "OK"),
    ]
    at_exit, at_step = assert_fails_in_do_step(
        res, 0, H, "AttitudeMFISMC (driver): initialisation failed: ValueError: parameter G=",
        logged_in=("fmi2ExitInitializationMode", "fmi2DoStep"))
    assert at_exit == at_step
    # the G it names is the shipped one with the three diagonal entries set
    g = re.search(r"parameter G=\(([^)]*)\) is invalid", at_exit)
    G = np.array([float(x) for x in g.group(1).split(",")]).reshape(3, 3)
    assert G[0, 0] == 1.0 and G[1, 1] == 1.0 and G[2, 2] == 1e-7
    cond = np.linalg.cond(G, 2)
    assert cond > 1e6
    assert f"its condition number {cond:.3g} exceeds 1e+06" in at_exit, at_exit


BAD_PARAMETER = {
    "PositionASMC": ("m_nom", -1.0, "it must be finite and > 0"),
    "PositionPID": ("m_nom", 0.0, "it must be finite and > 0"),
    "PositionBS": ("c1_z", -2.0, "it must be finite and > 0"),
    "PositionSMC": ("tilt_max", 2.0, "it must be < pi/2 rad"),
    "AttitudeMFISMC": ("k2_phi", -1.0, "it must be finite and > 0"),
    "AttitudePID": ("kp3_phi", -6.0, "it must be finite and > 0"),
}


def test_every_controller_of_the_catalogue_has_a_refused_parameter():
    assert sorted(BAD_PARAMETER) == sorted((*POSITION, *ATTITUDE))


@pytest.mark.parametrize("name", list(BAD_PARAMETER))
def test_bad_parameter_fails_the_first_do_step(built_fmus, tmp_path, name):
    var, value, rule = BAD_PARAMETER[name]
    res = run_controller(built_fmus, tmp_path, name, {var: value},
                         controller_inputs(name, 3))
    assert ("fmi2ExitInitializationMode", "OK", 0.0) in res["calls"]
    at_exit, at_step = assert_fails_in_do_step(
        res, 0, H, f"{name} (driver): initialisation failed: ValueError: "
        f"parameter {var}={value!r} is invalid: {rule}",
        logged_in=("fmi2ExitInitializationMode", "fmi2DoStep"))
    assert at_exit == at_step


def test_derivative_filter_too_fast_for_the_step_fails_in_do_step(built_fmus, tmp_path):
    """deriv_N is checked against the step size, which only doStep knows: initialisation
    logs nothing, the first doStep returns Discard with the reason."""
    res = run_controller(built_fmus, tmp_path, "AttitudePID", {"deriv_N": 2.0 / H},
                         attitude_inputs(3))
    (msg,) = assert_fails_in_do_step(
        res, 0, H, "AttitudePID (driver): t=0: ValueError: parameter deriv_N=2000.0 is "
        f"invalid for step h={H!r}: the explicit-Euler derivative filter needs h*deriv_N < 2")


@pytest.mark.parametrize("name", list(CASES))
def test_nan_input_fails_the_step_naming_the_input(built_fmus, tmp_path, name):
    u = controller_inputs(name, 4)
    ins = [v.name for v in slave_class(name).INPUTS]
    bad = ins[-2]  # a measured state: x/vx ... for a position, q for an attitude controller
    u[2, -2] = np.nan
    res = run_controller(built_fmus, tmp_path, name, {}, u)
    (msg,) = assert_fails_in_do_step(res, 2, H, f"input {bad} is not finite")
    assert msg.startswith(f"{name} (driver): t={2 * H:.6g}: input {bad} is not finite"), msg
