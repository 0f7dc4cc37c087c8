"""Property-based tests: any assembly file (TOML or SSP) and any ``--set`` value is run
or refused with the project's own error (``AssemblyError``, or ``FMUFormatError`` for an
archive) naming what it refuses, never an error of another kind (a raw ``ValueError``
from ``float()`` is a failure here); what is accepted is checked to hold the value
given; the master sets no fixed parameter after initialisation.

Each property draws at least :data:`EXAMPLES` random examples from a seed printed at the
start of the test (``QUADFMU_FUZZ_SEED=N`` replays one); no shrinking, no example
database, so the seed is the whole story.
"""

from __future__ import annotations

import functools
import math
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis import strategies as st

from orchestrator.cosim import instance as fmu_module
from orchestrator.cosim import master
from orchestrator.cosim.description import FMUFormatError
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.toml_reader import read_toml as load_assembly
from orchestrator.study.verbs import parse_sets

REPO = Path(__file__).resolve().parents[2]
FMUS = REPO / "fmus"
PAPER = REPO / "assemblies" / "paper.toml"
pytestmark = pytest.mark.skipif(not (FMUS / "QuadrotorPlant.fmu").exists(),
                                reason="fmus/ not built")
#: Random examples per property (at least 200, issue 21).
EXAMPLES = 200
#: The project's own refusals: nothing else may escape.
OURS = (AssemblyError, FMUFormatError)
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, database=None,
                    phases=[Phase.explicit, Phase.generate],
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])


def fuzz_seed() -> int:
    """The seed of this run's examples: ``$QUADFMU_FUZZ_SEED``, else fresh OS entropy
    (through numpy's SeedSequence); printed, so a failure can be replayed."""
    text = os.environ.get("QUADFMU_FUZZ_SEED")
    value = int(text) if text else int(np.random.SeedSequence().entropy % (1 << 32))
    print(f"fuzz seed: QUADFMU_FUZZ_SEED={value}")
    return value


def seeded(test):
    """Run the hypothesis test ``test`` from a printed seed."""
    @functools.wraps(test)
    def run(*args, **kwargs):
        value = fuzz_seed()
        try:
            hypothesis_seed(value)(test)(*args, **kwargs)
        except BaseException as exc:
            exc.add_note(f"fuzz seed: QUADFMU_FUZZ_SEED={value}")
            raise
    return run

_text = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)
_values = st.one_of(_text, st.integers(-10**20, 10**20).map(str),
                    st.floats(allow_nan=True, allow_infinity=True).map(repr),
                    st.sampled_from(["1_6", "0x10", "1e400", "-", ".", "true", "nan", ""]))
_vars = st.sampled_from(["plant.m", "plant.x[1]", "position.xbar_scale[3]", "attitude.G",
                         "plant.no_such", "nobody.m", "trajectory.t", "plant.z"])


_COMPONENTS = ("plant", "position", "attitude", "trajectory")


def _names_it(message: str, var: str) -> bool:
    """A refusal names the variable in full (``plant.m``); a component the assembly does
    not have is named itself (``'nobody'``). The component alone is not enough."""
    comp = var.partition(".")[0]
    return var in message if comp in _COMPONENTS else f"'{comp}'" in message


@seeded
@given(var=_vars, value=_values)
@SETTINGS
def test_set_values_are_run_or_refused_naming_the_variable(var, value):
    params = parse_sets([f"{var}={value}"])
    try:
        asm = load_assembly(PAPER, check=False).with_parameters(params, origin="--set")
        checked = master.prepare(asm, master.RunOptions(t_end=0.01))
    except OURS as e:
        assert _names_it(str(e), var), str(e)
        return
    # accepted: the prepared run holds the value given, as a finite number
    comp, _, name = var.partition(".")
    given_value = params[var]
    assert isinstance(given_value, int | float) and not isinstance(given_value, bool), value
    held = checked.parameters.get(comp, {}).get(name)
    assert held is not None, f"{var}={value!r} accepted but not applied"
    assert math.isfinite(held) and held == float(given_value), (var, value, held)
    assert checked.n_steps == 10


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


@seeded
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
    except OURS as e:
        assert str(path) in str(e) or key in str(e), str(e)  # names the file or the key
        return
    # accepted: a run on an integer grid that holds the value given
    assert checked.n_steps >= 1 and checked.step > 0 and checked.t_end > checked.t_start
    assert checked.n_steps == round((checked.t_end - checked.t_start) / checked.step)
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if key in ("step", "t_end", "t_start"):
        assert number and getattr(checked, key) == value, (key, value)
    elif key == "every":
        plant = next(c for c in checked.assembly.components if c.name == "plant")
        assert type(value) is int and plant.every == value, (key, value)
    elif key == "order":
        assert sorted(checked.order) == sorted(_COMPONENTS), value


@pytest.fixture(scope="module")
def paper_ssp(tmp_path_factory) -> Path:
    from orchestrator.cosim.system.ssp_writer import write_ssp

    path = tmp_path_factory.mktemp("ssp") / "paper.ssp"
    write_ssp(load_assembly(PAPER, check=False).with_experiment(t_end=1.0), path)
    return path


_attrs = st.sampled_from(['step="0.001"', 'every="1"', 'stopTime="1.0"', 'startTime="0.0"'])


@pytest.mark.slow
@seeded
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
        checked = master.prepare(bad, master.RunOptions())
    except OURS as e:
        # the archive and the field, by its SSP or its run name (a stopTime that gives
        # no time grid is refused as t_end); for a character XML forbids, the XML's line
        names = (name, {"stopTime": "t_end", "startTime": "t_start"}.get(name, name),
                 "not well-formed XML")
        assert "bad.ssp" in str(e) and any(n in str(e) for n in names), str(e)
        return
    # accepted: the text was a number that the run holds, or blank (the attribute
    # left out: the value the archive had before)
    assert checked.n_steps >= 1
    before = float(attr.partition("=")[2].strip('"'))
    number = before if not value.strip() else float(value)
    held = {"step": checked.step, "stopTime": checked.t_end, "startTime": checked.t_start}
    if name in held:
        assert held[name] == number, (name, value, held[name])
    else:  # every, of the first component that declares it
        assert number in {c.every for c in checked.assembly.components}, value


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
