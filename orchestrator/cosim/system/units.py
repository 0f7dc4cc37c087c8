"""Units as SSP describes them: a name and SI base-unit exponents (a connector's unit
becomes an ``ssc:Unit`` definition in the SSD the writer makes)."""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["Unit", "parse_unit"]

_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_SYMBOLS = {
    "1": {},
    "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "A": {"A": 1}, "K": {"K": 1},
    "mol": {"mol": 1}, "cd": {"cd": 1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2}, "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3}, "Pa": {"kg": 1, "m": -1, "s": -2},
    "Hz": {"s": -1}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
}
_FACTOR = re.compile(r"([A-Za-z]+|1)(-?\d+)?")


@dataclass(frozen=True)
class Unit:
    """A unit as SSP describes it: a name and SI base-unit exponents.

    Attributes
    ----------
    name : str
        As in the FMU (``"N.m.s2/rad2"``).
    exponents : tuple of (str, int)
        Non-zero exponents of ``kg m s A K mol cd rad``, in that order.
    """

    name: str
    exponents: tuple[tuple[str, int], ...]


def parse_unit(name: str) -> Unit | None:
    """Parse a unit name of the form ``N.m.s2/rad2`` or ``1/(kg.m2)``.

    Factors are joined by ``.``, an integer after a symbol is its exponent, one ``/``
    divides (the divisor may be in parentheses). Known symbols: the SI base units, ``rad``,
    ``1``, and ``N J W Pa Hz V``.

    Returns
    -------
    Unit or None
        None when the name does not parse (the connector is then written without unit).
    """
    num, sep, den = name.strip().partition("/")
    if not num or "/" in den or (sep and not den):
        return None
    if den.startswith("(") and den.endswith(")"):
        den = den[1:-1]
    exps: dict[str, int] = {}
    for part, sign in ((num, 1), (den, -1)):
        if not part:
            continue
        for factor in part.split("."):
            match = _FACTOR.fullmatch(factor)
            if match is None or match.group(1) not in _SYMBOLS:
                return None
            power = int(match.group(2) or 1)
            for base, e in _SYMBOLS[match.group(1)].items():
                exps[base] = exps.get(base, 0) + sign * power * e
    return Unit(name, tuple((b, exps[b]) for b in _BASE if exps.get(b)))
