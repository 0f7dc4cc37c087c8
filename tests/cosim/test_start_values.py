"""Issue 11, points 4 and 5: start values for initial states and inputs; literal names.

``QfT11State`` (fmu_src/qf_t11_state.py): ``x[1]`` (output, initial="exact", start 1)
integrates ``k_local * u`` (``k_local`` a local with initial="exact"; ``u`` an input,
start 0); ``der(x)`` (initial="calculated") feeds through from ``u``.
"""

from __future__ import annotations

import pytest

from orchestrator.cosim.master import run
from orchestrator.cosim.system.checks import check_assembly
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.model import Assembly, Component, Experiment
from orchestrator.cosim.system.toml_reader import parse_assembly
from tests.cosim.t11_common import t11_fmus

H, N = 0.5, 4


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return t11_fmus(tmp_path_factory)


def state(fmus, record=None, **params) -> Assembly:
    return Assembly(
        name="state",
        experiment=Experiment(step=H, t_end=N * H),
        components=(Component("st", fmus["state"].name, parameters=params),),
        record=record,
        fmu_dir=fmus["state"].parent,
    )


def test_initial_state_local_and_unconnected_input_take_start_values(fmus):
    r = run(state(fmus, **{"x[1]": 3.0, "k_local": 2.0, "u": 0.25}))
    assert r["st.x[1]"].tolist() == [3.0 + 2.0 * 0.25 * H * k for k in range(N + 1)]
    assert r["st.der(x)"].tolist() == [0.5] * (N + 1)


def test_start_values_from_toml_and_set(fmus, tmp_path):
    data = {"experiment": {"step": H, "t_end": N * H},
            "components": {"st": {"fmu": fmus["state"].name,
                                  "parameters": {"x[1]": -1.0, "u": 1.0}}}}
    asm = parse_assembly(data, base_dir=fmus["state"].parent)
    assert run(asm)["st.x[1]"][-1] == -1.0 + N * H
    assert run(asm, params={"st.u": 2.0})["st.x[1]"][-1] == -1.0 + 2 * N * H  # --set


def test_a_calculated_variable_is_refused_with_the_rule(fmus):
    with pytest.raises(AssemblyError) as info:
        check_assembly(state(fmus, **{"der(x)": 1.0}))
    text = str(info.value)
    assert "component 'st' (QfT11State.fmu): 'der(x)' = 1.0" in text
    assert "initial='calculated'" in text and "initial='exact' or 'approx', and inputs" in text


def test_names_with_brackets_and_parentheses_are_recorded_literally(fmus):
    r = run(state(fmus, record=("st.x[1]", "st.der(x)")))
    assert r.dtype.names == ("time", "st.x[1]", "st.der(x)")
    assert run(state(fmus, record=("st.x[[]1]*",))).dtype.names == ("time", "st.x[1]")
    assert run(state(fmus, record=("st.der*",))).dtype.names == ("time", "st.der(x)")
    with pytest.raises(AssemblyError, match=r"has no output 'x\[2\]'.*is literal"):
        check_assembly(state(fmus, record=("st.x[2]",)))
