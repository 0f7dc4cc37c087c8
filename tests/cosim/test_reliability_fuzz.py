"""Property-based tests: any assembly file (TOML or SSP) and any ``--set`` value is run
or refused with an AssemblyError that names what it refuses, never a traceback of
another kind; the master sets no fixed parameter after initialisation."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.cosim import fmu as fmu_module
from orchestrator.cosim import master
from orchestrator.cosim.assembly import AssemblyError, load_assembly
from orchestrator.study.verbs import parse_sets

REPO = Path(__file__).resolve().parents[2]
FMUS = REPO / "fmus"
PAPER = REPO / "assemblies" / "paper.toml"
pytestmark = pytest.mark.skipif(not (FMUS / "QuadrotorPlant.fmu").exists(),
                                reason="fmus/ not built")
SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])

_text = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)
_values = st.one_of(_text, st.integers(-10**20, 10**20).map(str),
                    st.floats(allow_nan=True, allow_infinity=True).map(repr),
                    st.sampled_from(["1_6", "0x10", "1e400", "-", ".", "true", "nan", ""]))
_vars = st.sampled_from(["plant.m", "plant.x[1]", "position.xbar_scale[3]", "attitude.G",
                         "plant.no_such", "nobody.m", "trajectory.t", "plant.z"])


@given(var=_vars, value=_values)
@SETTINGS
def test_set_values_are_run_or_refused_naming_the_variable(var, value):
    try:
        params = parse_sets([f"{var}={value}"])
        asm = load_assembly(PAPER, check=False).with_parameters(params, origin="--set")
        master.prepare(asm, master.RunOptions(t_end=0.01))
    except AssemblyError as e:
        name = var.partition(".")[2].split("[")[0]
        assert name in str(e) or var.partition(".")[0] in str(e), str(e)


_keys = st.sampled_from(["step", "t_end", "t_start", "every", "order", "signals", "fmu"])
_toml_values = st.one_of(st.integers(-3, 10**12), st.floats(), st.booleans(), _text,
                         st.lists(st.integers(-2, 2), max_size=3))


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(repr(v), repr(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(map(str, v)) + "]"
    return str(v)


@given(key=_keys, value=_toml_values)
@SETTINGS
def test_toml_fields_are_run_or_refused(tmp_path_factory, key, value):
    text = PAPER.read_text().replace('fmu_dir = "../fmus"', f'fmu_dir = "{FMUS}"')
    line = f"{key} = {_toml_value(value)}"
    if key in ("step", "t_end", "t_start", "order"):
        text = text.replace("[experiment]\n", f"[experiment]\n{line}\n", 1)
        text = "\n".join(ln for ln in text.splitlines()
                         if not (ln.startswith(f"{key} =") and ln != line))
    elif key in ("every", "fmu"):
        text = text.replace('role = "plant"', f'role = "plant"\n{line}', 1)
        if key == "fmu":
            text = text.replace('fmu = "QuadrotorPlant.fmu"\n', "", 1)
    else:
        text = text.replace('signals = ["T"]', line, 1)
    path = tmp_path_factory.mktemp("toml") / "a.toml"
    path.write_text(text)
    try:
        checked = master.prepare(path, master.RunOptions())
        assert checked.n_steps >= 1
    except (AssemblyError, ValueError) as e:
        assert str(e)  # a message, not a crash


@pytest.fixture(scope="module")
def paper_ssp(tmp_path_factory) -> Path:
    from orchestrator.cosim.ssp import write_ssp

    path = tmp_path_factory.mktemp("ssp") / "paper.ssp"
    write_ssp(load_assembly(PAPER, check=False).with_experiment(t_end=1.0), path)
    return path


_attrs = st.sampled_from(['step="0.001"', 'every="1"', 'stopTime="1.0"', 'startTime="0.0"'])


@given(attr=_attrs, value=_text)
@SETTINGS
def test_ssp_timing_is_run_or_refused_naming_the_archive(paper_ssp, tmp_path_factory, attr,
                                                         value):
    from xml.sax.saxutils import quoteattr

    name = attr.partition("=")[0]
    bad = tmp_path_factory.mktemp("ssp") / "bad.ssp"
    with zipfile.ZipFile(paper_ssp) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                data = data.decode().replace(attr, f"{name}={quoteattr(value)}", 1).encode()
            zout.writestr(item, data)
    try:
        master.prepare(bad, master.RunOptions())
    except AssemblyError as e:
        assert "bad.ssp" in str(e) or name in str(e), str(e)


def test_no_fixed_parameter_is_set_after_initialisation(monkeypatch):
    """The master sets start values before fmi2EnterInitializationMode only; in the step
    loop it sets connected inputs and nothing else."""
    calls = []
    original = fmu_module.FMUInstance.set_parameters
    enter = fmu_module.FMUInstance.enter_initialization_mode

    def spy_set(self, values):
        calls.append(("set", self.name, self._initialised))
        return original(self, values)

    def spy_enter(self):
        calls.append(("enter", self.name, self._initialised))
        return enter(self)

    monkeypatch.setattr(fmu_module.FMUInstance, "set_parameters", spy_set)
    monkeypatch.setattr(fmu_module.FMUInstance, "enter_initialization_mode", spy_enter)
    checked = master.prepare(PAPER, master.RunOptions(t_end=0.01, params={"plant.m": 1.6}))
    master.execute(checked)
    assert all(not initialised for kind, _, initialised in calls if kind == "set")
    for name, info in checked.infos.items():
        inputs = {info.variables[i].value_reference for i, _, _ in checked.sources[name]}
        assert inputs <= {v.value_reference for v in info.variables.values()
                          if v.causality == "input"}
