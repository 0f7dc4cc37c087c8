"""Every law satisfies the law contract of fmu_base.slave (the Law protocol), no FMI."""

from __future__ import annotations

import importlib
import inspect
import json

import pytest

from fmu_base.slave import Law
from orchestrator.build import FMUS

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
