"""Every law satisfies the law contract of fmu_base.slave (the Law protocol), no FMI."""

from __future__ import annotations

import ast
import importlib
import inspect
import json
import textwrap

import pytest

from fmu_base.slave import Law
from orchestrator.fmubuild.catalogue import FMUS

METHODS = ("initial_outputs", "step", "get_state", "set_state")


def _fmu_and_law(spec):
    cls = getattr(importlib.import_module(spec.module), spec.name)
    obj = cls(instance_name="contract")
    return cls, obj.make_law(obj.params())


def _arg_names(func):
    return [n for n in inspect.signature(func).parameters if n != "self"]


@pytest.mark.parametrize("spec", FMUS, ids=lambda s: s.name)
def test_law_satisfies_the_protocol(spec):
    cls, law = _fmu_and_law(spec)
    assert isinstance(law, Law)
    for m in METHODS:  # same arguments, by name, as the protocol
        assert _arg_names(getattr(type(law), m)) == _arg_names(getattr(Law, m)), m
    assert tuple(v.name for v in cls.INPUTS) == tuple(law.INPUTS)
    assert tuple(v.name for v in cls.OUTPUTS) == tuple(law.OUTPUTS)


@pytest.mark.parametrize("spec", FMUS, ids=lambda s: s.name)
def test_law_keeps_the_contract_on_a_step(spec):
    cls, law = _fmu_and_law(spec)
    assert len(law.initial_outputs(0.0)) == len(law.OUTPUTS)
    u = [float(v.start) for v in cls.INPUTS]
    y = law.step(0.0, 1e-3, u)
    assert len(y) == len(law.OUTPUTS) and all(isinstance(v, float) for v in y)
    state = json.loads(json.dumps(law.get_state()))  # JSON-serialisable
    twin = _fmu_and_law(spec)[1]
    twin.set_state(state)
    assert list(twin.step(1e-3, 1e-3, u)) == list(law.step(1e-3, 1e-3, u))


def _unpacks_of_u(func):
    """Target names of every ``a, b, ... = u`` in the source of ``func``."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(func)))
    return [
        [t.id for t in node.targets[0].elts]
        for node in ast.walk(tree)
        if isinstance(node, ast.Assign)
        and isinstance(node.value, ast.Name)
        and node.value.id == "u"
        and isinstance(node.targets[0], ast.Tuple)
    ]


@pytest.mark.parametrize("spec", FMUS, ids=lambda s: s.name)
def test_a_law_that_unpacks_its_inputs_names_them_in_port_order(spec):
    """Laws read u by name: an unpacking ``xd, ..., vz = u`` lists exactly the port table."""
    _, law = _fmu_and_law(spec)
    for names in _unpacks_of_u(type(law).step):
        assert len(names) == len(law.INPUTS)
        for got, port in zip(names, law.INPUTS, strict=True):
            assert got in ("_", port), (got, port)
