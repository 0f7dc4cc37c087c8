"""Property-based tests over FMU parameter values (hypothesis), through the real FMUs.

Any value of any parameter, set with the right or the wrong setter (finite, huge, NaN,
inf, negative, an Integer set on a Real and back): the process never crashes, every FMI
call returns OK or Discard, and every refusal (an Error logged, a Discard at the first
doStep) names the variable. One example is a batch of runs, each on a fresh instance in
one driver process (``runs``), so that the subprocess start is paid once per batch.
"""

from __future__ import annotations

import json

import pytest
from fmpy import read_model_description
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from tests.conftest import drive

H = 1e-3
FMUS = ["QuadrotorPlant", "PositionASMC", "AttitudeMFISMC"]

REALS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, -1.0, 1e-300, 1e300, -1e300, 1.7976931348623157e308]),
)
INTS = st.one_of(st.integers(-(2**31), 2**31 - 1), st.sampled_from([0, 1, -1, 2, 3, 4, 5]))


def parameters(path):
    md = read_model_description(str(path))
    return [(v.name, v.type) for v in md.modelVariables if v.causality == "parameter"]


@st.composite
def one_run(draw, params):
    """A run: 1-3 parameters set, each with its own setter or the other one."""
    chosen = draw(st.lists(st.sampled_from(params), min_size=1, max_size=3, unique=True))
    calls, names = [["setupExperiment", 0.0]], []
    for name, kind in chosen:
        wrong = draw(st.booleans()) and draw(st.booleans())  # one in four
        setter = {"Real": "setReal", "Integer": "setInteger"}[kind]
        if wrong:
            setter = "setInteger" if kind == "Real" else "setReal"
        value = draw(INTS) if setter == "setInteger" else draw(REALS)
        calls.append([setter, [name], [value]])
        names.append(name)
    calls += [["enterInitializationMode"], ["exitInitializationMode"],
              ["doStep", 0.0, H], ["doStep", H, H], ["terminate"]]
    return {"script": calls, "names": names}


@pytest.mark.parametrize("fmu", FMUS)
def test_any_parameter_value_is_refused_by_name_or_runs(built_fmus, tmp_path_factory, fmu):
    params = parameters(built_fmus[fmu])

    # no shrinking: each example is a subprocess; the failing batch is printed as drawn
    @settings(max_examples=5, deadline=None, derandomize=True,
              phases=[Phase.explicit, Phase.generate],
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(st.lists(one_run(params), min_size=4, max_size=4))
    def check(runs):
        tmp = tmp_path_factory.mktemp("fuzz")
        res = drive(built_fmus[fmu], {"runs": [{"script": r["script"]} for r in runs]}, tmp)
        for r, rec in zip(runs, json.loads(str(res["runs"])), strict=True):
            bad = [c for c in rec["calls"] if c[1] not in ("OK", "Discard")]
            assert bad == [], (r, rec["calls"], rec["messages"])
            for status, _cat, msg, call, _t in rec["messages"]:
                if status == "OK":
                    continue
                # the refusal names a parameter of the run (or, past initialisation, the
                # law's own variable in a doStep: a huge value may make the state diverge)
                named = any(n.split("[")[0] in msg for n in r["names"])  # F1[1,2]: F1
                assert named or (call == "fmi2DoStep" and " state " in f" {msg}"), (r, msg)
            discards = [c for c in rec["calls"] if c[1] == "Discard"]
            assert all(c[0] == "fmi2DoStep" for c in discards), rec["calls"]

    check()
