"""Validation and coercion of the laws' parameters, one set of rules for every FMU.

Every law keeps its parameters in a frozen dataclass derived from :class:`Parameters`;
each field's default is the FMU parameter's default, and its *kind* is the type of that
default:

- ``int``: an FMI Integer; the value must be an integer (``numbers.Integral``, not a
  bool) and is stored as ``int``;
- ``float``: an FMI Real; the value must be a finite real number (``numbers.Real``, not
  a bool) and is stored as ``float``;
- ``tuple``: an array parameter of the default's length; it must hold that many finite
  real numbers and is stored as a tuple of ``float``.

:class:`Parameters` coerces every field by these rules, then calls the class's own
:meth:`Parameters.validate` for its further rules (signs, ranges, choices). Every
refusal is a ``ValueError`` whose message names the parameter, its value and the rule:
``parameter m=-1.0 is invalid: it must be finite and > 0``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import fields


def invalid(name: str, value, rule: str) -> ValueError:
    """The error for a bad parameter value.

    Parameters
    ----------
    name : str
        Parameter name.
    value : object
        The refused value (shown with ``repr``).
    rule : str
        The rule it breaks, as a clause: ``"it must be finite and > 0"``.

    Returns
    -------
    ValueError
        To be raised by the caller.
    """
    return ValueError(f"parameter {name}={value!r} is invalid: {rule}")


def _is_real(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def coerce_value(name: str, value, default):
    """``value`` coerced to the kind of ``default`` (see the module docstring).

    Raises
    ------
    ValueError
        naming the parameter, its value and the rule it breaks.
    """
    if isinstance(default, tuple):
        try:
            items = tuple(value)
        except TypeError:
            items = None
        n = len(default)
        if items is None or len(items) != n or not all(map(_is_real, items)):
            raise invalid(name, value, f"it must hold {n} numbers")
        t = tuple(float(x) for x in items)
        if not all(map(math.isfinite, t)):
            raise invalid(name, t, "it must be finite")
        return t
    if isinstance(default, int) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise invalid(name, value, "it must be an integer")
        return int(value)
    if not _is_real(value):
        raise invalid(name, value, "it must be a real number")
    v = float(value)
    if not math.isfinite(v):
        raise invalid(name, v, "it must be finite")
    return v


class Parameters:
    """Base of the laws' frozen parameter dataclasses.

    After the dataclass ``__init__`` every field is coerced by :func:`coerce_value`
    (kind from its default), then :meth:`validate` checks the class's own rules.
    """

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, coerce_value(f.name, getattr(self, f.name), f.default))
        self.validate()

    def validate(self) -> None:
        """Further rules of the subclass; raise :func:`invalid` errors. Nothing by default."""


def check_positive(obj, *names, allow_zero=False):
    """Fields (scalars or arrays) that must be ``> 0`` (``>= 0`` with ``allow_zero``).

    Raises
    ------
    ValueError
        naming the first parameter that breaks the rule, its value and the rule.
    """
    rule = ">= 0" if allow_zero else "> 0"
    for n in names:
        v = getattr(obj, n)
        for x in v if isinstance(v, tuple) else (v,):
            if not (_is_real(x) and math.isfinite(x)) or (x < 0 if allow_zero else x <= 0):
                raise invalid(n, v, f"it must be finite and {rule}")


def check_flag(obj, *names):
    """Integer 0/1 switches.

    Raises
    ------
    ValueError
        naming the parameter, its value and the rule.
    """
    for n in names:
        v = getattr(obj, n)
        if v not in (0, 1):
            raise invalid(n, v, "it must be the integer 0 or 1")


def params_from(cls, params: dict):
    """Build the parameter dataclass ``cls`` from an FMU parameter dict.

    Raises
    ------
    ValueError
        naming any parameter ``cls`` does not know, or a bad value.
    """
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {', '.join(unknown)} for {cls.__name__}: "
            f"the known ones are {', '.join(sorted(known))}"
        )
    return cls(**params)
