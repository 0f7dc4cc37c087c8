"""Our FMUs driven wrongly by a host (docs/fmu-host-contract.md), through the real FMUs in
the subprocess driver: unknown value references, sets of outputs and of fixed parameters
after initialisation, wrong types, calls out of order, broken FMU states.

Each call returns OK (a getter the right number of values, NaN or 0 where the reference
is wrong), the FMU logs an Error naming the call, the reference, the variable and the
value, the next doStep returns Discard quoting it, and the process ends cleanly: with
pythonfmu's own dispatch each of these was fmi2Fatal, and the host's next call a SIGSEGV.
"""

from __future__ import annotations

import json
import math

import pytest

from tests.conftest import drive

H = 1e-3
INIT = [["setupExperiment", 0.0], ["enterInitializationMode"], ["exitInitializationMode"]]
BAD_VR = 0xFFFFFFFF  # the "no reference" many hosts use


def vr_of(built_fmus, fmu, name):
    from fmpy import read_model_description

    md = read_model_description(str(built_fmus[fmu]))
    return next(v.valueReference for v in md.modelVariables if v.name == name)


def script(built_fmus, tmp_path, calls, fmu="QuadrotorPlant", keep_going=True):
    res = drive(built_fmus[fmu], {"script": calls, "keep_going": keep_going}, tmp_path)
    assert res["foreign"] == {}
    res["returns"] = json.loads(str(res["returns"]))
    return res


def statuses(res):
    return [(c[0], c[1]) for c in res["calls"]]


def errors(res):
    return [(m[3], m[2]) for m in res["messages"] if m[0] != "OK"]


def assert_only_discards(res, n_discard):
    """Every call returned OK but the last ``n_discard`` doSteps (Discard); freed once."""
    bad = [c for c in statuses(res) if c[1] != "OK"]
    assert bad == [("fmi2DoStep", "Discard")] * n_discard, res["calls"]
    assert res["counts"]["fmi2FreeInstance"] == 1
    assert res["counts"].get("fmi2Terminate", 0) >= 1


@pytest.mark.parametrize("vr", [99999, BAD_VR])
def test_set_real_of_an_unknown_reference(built_fmus, tmp_path, vr):
    res = script(built_fmus, tmp_path, [
        ["setupExperiment", 0.0], ["setReal", ["T", vr], [15.0, 2.5]],
        ["enterInitializationMode"], ["exitInitializationMode"],
        ["getReal", ["T"]], ["doStep", 0.0, H], ["doStep", H, H], ["terminate"]])
    assert_only_discards(res, 2)
    assert res["returns"] == [["getReal", [15.0]]]  # the known reference was set
    msg = f"fmi2SetReal: value reference {vr} is not a variable of this FMU; the value 2.5 " \
          "is ignored"
    assert errors(res) == [
        ("fmi2SetReal", f"QuadrotorPlant (driver): {msg}"),
        ("fmi2DoStep", f"QuadrotorPlant (driver): t=0: refused after an earlier error: {msg}"),
        ("fmi2DoStep", f"QuadrotorPlant (driver): t=0.001: refused after an earlier error: "
                       f"{msg}"),
    ]


def test_set_of_an_output_while_stepping(built_fmus, tmp_path):
    vr = vr_of(built_fmus, "QuadrotorPlant", "x")
    res = script(built_fmus, tmp_path, INIT + [
        ["doStep", 0.0, H], ["getReal", ["x"]], ["setReal", ["x"], [7.0]], ["getReal", ["x"]],
        ["doStep", H, H], ["terminate"]])
    assert_only_discards(res, 1)
    before, after = res["returns"]
    assert after == before and after[1][0] != 7.0  # the value was ignored
    msg = (f"fmi2SetReal: value reference {vr} (x, Real output) is an output and cannot be "
           "set; the value 7.0 is ignored")
    assert errors(res) == [("fmi2SetReal", f"QuadrotorPlant (driver): {msg}"),
                           ("fmi2DoStep", f"QuadrotorPlant (driver): t=0.001: refused after an "
                                          f"earlier error: {msg}")]


def test_fixed_parameter_set_after_initialisation_is_refused(built_fmus, tmp_path):
    """Defect 6: the new mass was returned by getReal while the dynamics kept the old one."""
    vr = vr_of(built_fmus, "QuadrotorPlant", "m")
    res = script(built_fmus, tmp_path, [
        ["setupExperiment", 0.0], ["setReal", ["m"], [1.6]],  # allowed before initialisation
        ["enterInitializationMode"], ["setReal", ["m"], [1.7]],  # and during it
        ["exitInitializationMode"], ["getReal", ["m"]],
        ["setReal", ["m"], [2.0]], ["getReal", ["m"]], ["getFMUstate"], ["setFMUstate"],
        ["getReal", ["m"]], ["doStep", 0.0, H], ["terminate"]])
    assert_only_discards(res, 1)
    assert res["returns"] == [["getReal", [1.7]]] * 3
    msg = (f"fmi2SetReal: value reference {vr} (m, Real parameter) is a fixed parameter and "
           "cannot be set after fmi2ExitInitializationMode; the value 2.0 is ignored")
    assert errors(res)[0] == ("fmi2SetReal", f"QuadrotorPlant (driver): {msg}")
    assert errors(res)[-1][0] == "fmi2DoStep" and msg in errors(res)[-1][1]


def test_getters_return_one_value_per_reference(built_fmus, tmp_path):
    res = script(built_fmus, tmp_path, INIT + [
        ["getReal", ["x", 99999, "z", "seed"]], ["getInteger", ["seed", "m", BAD_VR]],
        ["terminate"]])
    assert_only_discards(res, 0)
    (_, real), (_, integer) = res["returns"]
    assert real[0] == 0.45 and real[2] == 0.45 and math.isnan(real[1]) and math.isnan(real[3])
    assert integer == [0, 0, 0]  # seed is 0 by default; m is a Real; BAD_VR unknown
    seed, m = (vr_of(built_fmus, "QuadrotorPlant", n) for n in ("seed", "m"))
    assert [e[1].split(": ", 1)[1] for e in errors(res)] == [
        "fmi2GetReal: value reference 99999 is not a variable of this FMU; nan is returned "
        "in its place",
        f"fmi2GetReal: value reference {seed} (seed, Integer parameter) is not a Real; nan is "
        "returned in its place",
        f"fmi2GetInteger: value reference {m} (m, Real parameter) is not an Integer; 0 is "
        "returned in its place",
        f"fmi2GetInteger: value reference {BAD_VR} is not a variable of this FMU; 0 is "
        "returned in its place",
    ]


def test_wrong_types_are_refused_naming_the_variable(built_fmus, tmp_path):
    m, seed = (vr_of(built_fmus, "PositionASMC", n) for n in ("m_nom", "seed"))
    res = script(built_fmus, tmp_path, [
        ["setupExperiment", 0.0], ["setInteger", ["m_nom"], [3]], ["setReal", ["seed"], [2.0]],
        ["enterInitializationMode"], ["exitInitializationMode"], ["doStep", 0.0, H],
        ["terminate"]], fmu="PositionASMC")
    assert_only_discards(res, 1)
    assert [e[1].split(": ", 1)[1] for e in errors(res)][:2] == [
        f"fmi2SetInteger: value reference {m} (m_nom, Real parameter) is not an Integer; the "
        "value 3 is ignored",
        f"fmi2SetReal: value reference {seed} (seed, Integer parameter) is not a Real; the "
        "value 2.0 is ignored",
    ]


@pytest.mark.parametrize("calls, call, mode", [
    ([["setupExperiment", 0.0], ["doStep", 0.0, H]], None, None),
    ([["setupExperiment", 0.0], ["exitInitializationMode"]],
     "fmi2ExitInitializationMode", "instantiated"),
    (INIT + [["enterInitializationMode"]], "fmi2EnterInitializationMode", "stepping"),
    (INIT + [["setupExperiment", 1.0]], "fmi2SetupExperiment", "stepping"),
    ([["setupExperiment", 0.0], ["terminate"]], "fmi2Terminate", "instantiated"),
])
def test_calls_out_of_order(built_fmus, tmp_path, calls, call, mode):
    res = script(built_fmus, tmp_path, calls + [["doStep", 0.0, H], ["terminate"]],
                 fmu="AttitudeMFISMC")
    assert_only_discards(res, 1 + (call is None))
    errs = [e[1].split(": ", 1)[1] for e in errors(res)]
    if call is None:  # a doStep before initialisation is itself the refusal
        assert errs[0] == "t=0: fmi2DoStep is not allowed in instantiated (before " \
                          "initialisation)"
        return
    allowed = {"fmi2ExitInitializationMode": "initialisation mode",
               "fmi2EnterInitializationMode": "instantiated",
               "fmi2SetupExperiment": "instantiated", "fmi2Terminate": "stepping"}[call]
    msg = f"{call} is not allowed in {mode} (only in {allowed}); the call is ignored"
    assert errs[0] == msg
    assert errs[1].endswith(f"refused after an earlier error: {msg}") or "after an earlier " \
        f"error (and 1 more): {msg}" in errs[1], errs


def test_calls_after_terminate(built_fmus, tmp_path):
    res = script(built_fmus, tmp_path, INIT + [
        ["terminate"], ["setReal", ["T"], [1.0]], ["doStep", 0.0, H], ["terminate"]])
    assert_only_discards(res, 1)
    errs = [e[1].split(": ", 1)[1] for e in errors(res)]
    assert errs[0].endswith("(T, Real input) cannot be set after fmi2Terminate; the value 1.0 "
                            "is ignored")
    assert "refused after an earlier error" in errs[1]
    assert errs[2] == "fmi2Terminate is not allowed in terminated (only in stepping); the " \
                      "call is ignored"


def test_broken_fmu_state_is_refused(built_fmus, tmp_path):
    res = script(built_fmus, tmp_path, INIT + [
        ["doStep", 0.0, H], ["deSerializeFMUstate", "not a state"], ["setFMUstate"],
        ["doStep", H, H], ["terminate"]], fmu="PositionPID")
    assert_only_discards(res, 1)
    errs = [e[1] for e in errors(res)]
    assert "setFMUstate failed: ValueError: fmi2DeSerializeFMUstate failed: JSONDecodeError" \
        in errs[0], errs


def test_serialised_state_round_trip_still_works(built_fmus, tmp_path):
    res = script(built_fmus, tmp_path, INIT + [
        ["doStep", 0.0, H], ["getFMUstate"], ["serializeFMUstate"], ["setFMUstate"],
        ["doStep", H, H], ["terminate"]], fmu="AttitudeMFISMC")
    assert_only_discards(res, 0)
    assert errors(res) == []


def test_a_careless_host_survives_everything(built_fmus, tmp_path):
    """Every misuse above in one instance, the host going on after each: no crash."""
    res = script(built_fmus, tmp_path, [
        ["getReal", [BAD_VR, "x"]], ["setReal", [BAD_VR, "x", "m"], [1.0, 2.0, -1.0]],
        ["exitInitializationMode"], ["doStep", 0.0, H], ["setupExperiment", 0.0],
        ["enterInitializationMode"], ["exitInitializationMode"], ["setInteger", ["m"], [5]],
        ["setReal", ["m"], [3.0]], ["doStep", 0.0, H], ["deSerializeFMUstate", "{"],
        ["setFMUstate"], ["terminate"], ["terminate"], ["doStep", H, H]])
    assert [c for c in statuses(res) if c[1] not in ("OK", "Discard")] == []
    assert res["counts"]["fmi2FreeInstance"] == 1


def test_huge_finite_inputs_are_not_called_non_finite(built_fmus, tmp_path):
    """The input check sums the inputs: an overflow of that sum is no non-finite input."""
    big = [[1e308, 1e308, 0.0, 0.0]]  # finite, but their sum is inf
    res = drive(built_fmus["QuadrotorPlant"],
                {"inputs": big, "input_names": ["T", "Mx", "My", "Mz"], "h": H}, tmp_path)
    (msg,) = [m[2] for m in res["messages"] if m[0] != "OK"]
    assert "input" not in msg, msg  # the law's own refusal (the plant's state), not the check
    assert msg.startswith("QuadrotorPlant (driver): t=0: state "), msg
    bad = [[1e308, math.inf, 1e308, 0.0]]
    res = drive(built_fmus["QuadrotorPlant"],
                {"inputs": bad, "input_names": ["T", "Mx", "My", "Mz"], "h": H}, tmp_path)
    (msg,) = [m[2] for m in res["messages"] if m[0] != "OK"]
    assert msg == ("QuadrotorPlant (driver): t=0: input Mx is not finite "
                   "([1e+308, inf, 1e+308, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])")


def test_instantiate_free_cycles_leave_sys_path_alone(built_fmus, tmp_path):
    """pythonfmu puts the resources folder on sys.path at every fmi2Instantiate; the FMU
    takes it off when its last instance is freed (bench/bench_cycles.py measures more)."""
    run = {"params": {"m": 1.6}, "inputs": [[15.0, 0, 0, 0]] * 5, "input_names":
           ["T", "Mx", "My", "Mz"], "h": H}
    res = drive(built_fmus["QuadrotorPlant"], {"runs": [run] * 20}, tmp_path)
    assert int(res["status"]) == 0 and res["foreign"] == {}
    before, after = (int(x) for x in res["sys_path"])
    assert after == before, (before, after)
