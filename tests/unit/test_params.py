"""fmu_base.params: one coercion and validation rule set for every law's parameters."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from fmu_base.params import Parameters, check_flag, check_positive, params_from


@dataclass(frozen=True)
class Example(Parameters):
    gain: float = 1.0
    count: int = 3
    offsets: tuple = (0.0, 0.0)

    def validate(self):
        check_positive(self, "gain")
        check_positive(self, "offsets", allow_zero=True)


def test_each_field_is_coerced_to_the_kind_of_its_default():
    p = Example(gain=2, count=np.int64(4), offsets=[np.float32(0.5), 1])
    assert type(p.gain) is float and p.gain == 2.0
    assert type(p.count) is int and p.count == 4
    assert p.offsets == (0.5, 1.0) and all(type(x) is float for x in p.offsets)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"gain": "1"}, "parameter gain='1' is invalid: it must be a real number"),
        ({"gain": True}, "parameter gain=True is invalid: it must be a real number"),
        ({"gain": math.inf}, "parameter gain=inf is invalid: it must be finite"),
        ({"gain": 0.0}, "parameter gain=0.0 is invalid: it must be finite and > 0"),
        ({"count": 2.0}, "parameter count=2.0 is invalid: it must be an integer"),
        ({"count": False}, "parameter count=False is invalid: it must be an integer"),
        ({"offsets": (1.0,)}, "parameter offsets=(1.0,) is invalid: it must hold 2 numbers"),
        ({"offsets": 1.0}, "parameter offsets=1.0 is invalid: it must hold 2 numbers"),
        ({"offsets": (1.0, "a")},
         "parameter offsets=(1.0, 'a') is invalid: it must hold 2 numbers"),
        ({"offsets": (1.0, math.nan)},
         "parameter offsets=(1.0, nan) is invalid: it must be finite"),
        ({"offsets": (1.0, -1.0)},
         "parameter offsets=(1.0, -1.0) is invalid: it must be finite and >= 0"),
    ],
)  # fmt: skip
def test_a_refusal_names_the_parameter_its_value_and_the_rule(kw, message):
    with pytest.raises(ValueError) as e:
        Example(**kw)
    assert str(e.value) == message


def test_flags_and_unknown_names():
    @dataclass(frozen=True)
    class Flagged(Parameters):
        on: int = 0

        def validate(self):
            check_flag(self, "on")

    assert Flagged(on=1).on == 1
    with pytest.raises(ValueError, match=r"on=2 is invalid: it must be the integer 0 or 1"):
        Flagged(on=2)
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) of for Flagged"):
        params_from(Flagged, {"of": 1})
