"""Every controller FMU alone through fmpy (subprocess), inputs in, outputs compared
with the pure law on the same inputs; state save/restore; bad parameters reported."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator.build import FMUS
from tests.conftest import drive

SPECS = {s.name: s for s in FMUS}
POSITION = ["PositionASMC", "PositionPID", "PositionBS", "PositionSMC"]
ATTITUDE = ["AttitudeMFISMC", "AttitudePID"]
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


CASES = {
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
    assert int(res["status"]) == 0, res["stdout"]
    assert res["foreign"] == {}
    assert res["outputs"] == outs
    assert_allclose(res["y"], ref, rtol=1e-12, atol=1e-12)
    # restored state replays the same outputs bit for bit (RBF weights, TD, integrators)
    assert np.array_equal(res["y_replay"], res["y"][701:])


def test_ports_of_each_role_agree():
    """Every FMU of a role keeps the role's ports (SPEC §9): swap by file name alone."""
    for group in (POSITION, ATTITUDE):
        ports = {n: ([v.name for v in slave_class(n).INPUTS],
                     [v.name for v in slave_class(n).OUTPUTS]) for n in group}
        ref_in, ref_out = ports[group[0]]
        for n, (ins, outs) in ports.items():
            assert ins == ref_in, n
            assert outs[:3] == ref_out[:3], n


def test_ill_conditioned_G_is_refused_with_a_message(built_fmus, tmp_path):
    params = {"G[1,1]": 1.0, "G[2,2]": 1.0, "G[3,3]": 1e-7}
    u = attitude_inputs(3)
    job = {"params": params, "inputs": u.tolist(),
           "input_names": [v.name for v in slave_class("AttitudeMFISMC").INPUTS], "h": H}
    res = drive(built_fmus["AttitudeMFISMC"], job, tmp_path)
    assert int(res["status"]) == 1
    assert "condition number" in res["stdout"], res["stdout"]
