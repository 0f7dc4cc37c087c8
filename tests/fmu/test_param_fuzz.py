"""Property-based tests over FMU parameter values (hypothesis), through the real FMUs.

Any value of any parameter, set with the right or the wrong setter (finite, huge, NaN,
inf, negative, an Integer set on a Real and back): the process never crashes, every FMI
call returns OK or Discard, and every refusal (an Error logged, a Discard at the first
doStep) names the variable; a run that nothing refused reads back the values it set and
finite outputs after its steps.

Each FMU gets :data:`EXAMPLES` random runs drawn by hypothesis from a seed printed at the
start (``QUADFMU_FUZZ_SEED=N`` replays one). Hypothesis only draws them; they are then
flown in one driver process (``runs``, a fresh instance each) so that the subprocess
start is paid once per FMU, and every run is checked. A failure prints the seed and the
runs that broke the property.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from fmpy import read_model_description
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis import strategies as st

from tests.conftest import drive

H = 1e-3
FMUS = ["QuadrotorPlant", "PositionASMC", "AttitudeMFISMC"]
#: Random runs per FMU (at least 200, issue 21).
EXAMPLES = 200

REALS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, -1.0, 1e-300, 1e300, -1e300, 1.7976931348623157e308]),
)
INTS = st.one_of(st.integers(-(2**31), 2**31 - 1), st.sampled_from([0, 1, -1, 2, 3, 4, 5]))
#: Integer parameters that set how much work a step does (the plant's RK4 sub-steps per
#: step: 10^5 of them take 2 s a step): drawn from a small range, so that a run stays
#: short; every other Integer takes any 32-bit value.
WORK = {"n_substeps": st.integers(-(2**31), 64)}


def fuzz_seed() -> int:
    """``$QUADFMU_FUZZ_SEED``, else fresh OS entropy (numpy's SeedSequence); printed."""
    text = os.environ.get("QUADFMU_FUZZ_SEED")
    value = int(text) if text else int(np.random.SeedSequence().entropy % (1 << 32))
    print(f"fuzz seed: QUADFMU_FUZZ_SEED={value}")
    return value


def variables(path):
    md = read_model_description(str(path))
    params = [(v.name, v.type) for v in md.modelVariables if v.causality == "parameter"]
    outputs = [v.name for v in md.modelVariables if v.causality == "output"
               and v.type == "Real"]
    return params, outputs


@st.composite
def one_run(draw, params, outputs):
    """A run: 1-3 parameters set, each with its own setter or the other one; the values
    read back after the set, the outputs after two steps."""
    chosen = draw(st.lists(st.sampled_from(params), min_size=1, max_size=3, unique=True))
    calls, sets = [["setupExperiment", 0.0]], []
    for name, kind in chosen:
        wrong = draw(st.booleans()) and draw(st.booleans())  # one in four
        setter = {"Real": "setReal", "Integer": "setInteger"}[kind]
        if wrong:
            setter = "setInteger" if kind == "Real" else "setReal"
        if name in WORK:  # the work a step does grows with it: kept small
            value = draw(WORK[name]) if setter == "setInteger" else draw(REALS)
        else:
            value = draw(INTS) if setter == "setInteger" else draw(REALS)
        calls.append([setter, [name], [value]])
        sets.append((name, kind, setter, value))
    calls += [["enterInitializationMode"], ["exitInitializationMode"]]
    calls += [["getReal" if kind == "Real" else "getInteger", [name]]
              for name, kind, _, _ in sets]
    calls += [["doStep", 0.0, H], ["doStep", H, H], ["getReal", outputs], ["terminate"]]
    return {"script": calls, "sets": sets, "names": [s[0] for s in sets]}


def _same(got, kind, value) -> bool:
    if kind == "Integer":
        return got == value
    got, value = float(got), float(value)
    return got == value or (math.isnan(got) and math.isnan(value))


def check_run(r: dict, rec: dict) -> None:
    """The property for one run ``r`` and its record ``rec``."""
    bad = [c for c in rec["calls"] if c[1] not in ("OK", "Discard")]
    assert bad == [], (rec["calls"], rec["messages"])
    refused = False
    for status, _cat, msg, call, _t in rec["messages"]:
        if status == "OK":
            continue
        refused = True
        # the refusal names a parameter of the run (or, past initialisation, the law's
        # own variable in a doStep: a huge value may make the state diverge)
        named = any(n.split("[")[0] in msg for n in r["names"])  # F1[1,2]: F1
        assert named or (call == "fmi2DoStep" and " state " in f" {msg}"), msg
    discards = [c for c in rec["calls"] if c[1] == "Discard"]
    assert all(c[0] == "fmi2DoStep" for c in discards), rec["calls"]
    if refused or discards:
        return
    # nothing refused: each parameter reads back as set (a value of the other setter's
    # type as the variable's own type), and the outputs after the steps are finite
    got = rec["returns"]
    assert len(got) == len(r["sets"]) + 1, got
    for (name, kind, _setter, value), (_, (back,)) in zip(r["sets"], got, strict=False):
        assert _same(back, kind, value), (name, kind, value, back)
    outputs = got[-1][1]
    assert all(math.isfinite(y) for y in outputs), outputs


@pytest.mark.slow
@pytest.mark.parametrize("fmu", FMUS)
def test_any_parameter_value_is_refused_by_name_or_runs(built_fmus, tmp_path, fmu):
    params, outputs = variables(built_fmus[fmu])
    drawn: list = []
    seed = fuzz_seed()

    @hypothesis_seed(seed)
    @settings(max_examples=EXAMPLES, deadline=None, database=None,
              phases=[Phase.explicit, Phase.generate],
              suppress_health_check=[HealthCheck.function_scoped_fixture,
                                     HealthCheck.too_slow])
    @given(one_run(params, outputs))
    def draw(run):
        drawn.append(run)

    draw()
    assert len(drawn) >= EXAMPLES
    res = drive(built_fmus[fmu], {"runs": [{"script": r["script"]} for r in drawn]}, tmp_path)
    records = json.loads(str(res["runs"]))
    assert len(records) == len(drawn)
    broken = []
    for r, rec in zip(drawn, records, strict=True):
        try:
            check_run(r, rec)
        except AssertionError as exc:
            broken.append((r["script"], str(exc)[:600]))
    assert not broken, (f"{len(broken)} of {len(drawn)} runs broke the property "
                        f"(QUADFMU_FUZZ_SEED={seed}); the first: {broken[:3]}")
