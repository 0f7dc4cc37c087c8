"""Start values of a component, checked against its FMU before anything is instantiated.

A start value names a variable the FMU declares, settable before initialisation (FMI 2.0:
parameters, ``initial="exact"``/``"approx"``, inputs; :data:`START_RULE`), converts to its
type, lies within its declared ``min``/``max`` and, given as a list, gives every element of
the FMU's array in its shape.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from types import MappingProxyType

from orchestrator.cosim.description.model import FMUInfo
from orchestrator.cosim.instance import coerce_value
from orchestrator.cosim.system.errors import AssemblyError, suggest
from orchestrator.cosim.system.model import Component, ParamValue

__all__ = ["START_RULE", "start_values"]


def _default_initial(var) -> str:
    """FMI 2.0's default ``initial`` of a variable that states none."""
    if var.causality == "parameter" or var.variability == "constant":
        return "exact"
    return "calculated"


#: The rule of start values, quoted in refusals.
START_RULE = ("before initialisation a host may set parameters, variables with "
              "initial='exact' or 'approx', and inputs (FMI 2.0)")


_ELEMENT = re.compile(r"(?P<base>.+)\[(?P<index>[0-9]+(?:,[0-9]+)*)\]")


def _array_elements(info: FMUInfo, base: str) -> tuple[str, ...]:
    """The FMU's variables ``base[i]`` / ``base[i,j]``, in declaration order."""
    out = []
    for name in info.variables:
        m = _ELEMENT.fullmatch(name)
        if m and m.group("base") == base:
            out.append(name)
    return tuple(out)


def _shape(names: Sequence[str]) -> str:
    indices = [tuple(int(i) for i in _ELEMENT.fullmatch(n).group("index").split(","))
               for n in names]
    dims = {len(i) for i in indices}
    if len(dims) != 1:
        return f"{len(names)} elements"
    return "x".join(str(max(i[d] for i in indices)) for d in range(dims.pop()))


def _check_arrays(comp: Component, info: FMUInfo, where: str) -> None:
    """A start value given as a list must give every element of the FMU's array, in its
    shape (a shorter, longer or ragged list would be applied in part)."""
    for base, given in comp.arrays.items():
        origin = comp.origins.get(given[0], "") if given else ""
        label = f"{origin}: " if origin else ""
        elements = _array_elements(info, base)
        if not elements:
            var = info.variables.get(base)
            if var is not None:
                raise AssemblyError(
                    f"{where}: {label}{base!r} is a scalar {var.type}, got a list of "
                    f"{len(given)} values; give it one value")
            raise AssemblyError(
                f"{where}: {label}no array parameter {base!r}"
                f"{suggest(base, info.variables)}")
        if set(given) != set(elements):
            missing = [n for n in elements if n not in given]
            extra = [n for n in given if n not in elements]
            detail = []
            if missing:
                detail.append(f"missing {', '.join(missing[:4])}"
                              f"{' ...' if len(missing) > 4 else ''}")
            if extra:
                detail.append(f"not in the FMU {', '.join(extra[:4])}"
                              f"{' ...' if len(extra) > 4 else ''}")
            raise AssemblyError(
                f"{where}: {label}{base!r} is {_shape(elements)} ({len(elements)} "
                f"elements) in the FMU, but the value gives {len(given)} element(s) "
                f"({'; '.join(detail)}); an array value must give every element, in its "
                "shape")


def _check_range(var, value, shown: str, where: str) -> None:
    if var.type not in ("Real", "Integer", "Enumeration") or isinstance(value, str):
        return
    if var.type == "Real" and not math.isfinite(value):
        raise AssemblyError(f"{where}: {shown}: a Real start value must be finite")
    low, high = var.min, var.max
    if (low is not None and value < low) or (high is not None and value > high):
        lo = "-inf" if low is None else repr(low)
        hi = "inf" if high is None else repr(high)
        bounds = f"[{lo}, {hi}]"
        raise AssemblyError(
            f"{where}: {shown}: out of the variable's declared range {bounds} (min/max in "
            "modelDescription.xml)")


def start_values(comp: Component, info: FMUInfo) -> Mapping[str, ParamValue]:
    """The start values of ``comp``, converted to their FMI types (read-only).

    Raises
    ------
    AssemblyError
        Naming the component, its FMU file and the value (or its ``--set`` origin).
    """
    where = f"component {comp.name!r} ({info.path.name})"
    _check_arrays(comp, info, where)
    converted = {}
    for pname, value in comp.parameters.items():
        origin = comp.origins.get(pname)
        shown = f"{origin}={value!r}" if origin else f"{pname!r} = {value!r}"
        var = info.variables.get(pname)
        if var is None:
            label = f"{origin}: " if origin else ""
            raise AssemblyError(
                f"{where}: {label}no parameter {pname!r}{suggest(pname, info.variables)}"
            )
        initial = var.initial or _default_initial(var)
        settable = var.variability != "constant" and (
            var.causality in ("parameter", "input") or initial in ("exact", "approx"))
        if not settable or var.causality == "independent":
            raise AssemblyError(
                f"{where}: {shown}: {pname!r} is a {var.variability} "
                f"{var.causality} with initial={initial!r}, which cannot be given a start "
                f"value; {START_RULE}"
            )
        try:
            converted[pname] = coerce_value(var, value)
        except TypeError as exc:
            rule = ""
            if isinstance(value, str) and var.type in ("Real", "Integer", "Enumeration"):
                rule = (f"; {var.type} values are decimal numbers (e.g. 1.6, 16, 2e-3; no "
                        "'_', no hex)")
            raise AssemblyError(f"{where}: {shown}: start value {exc}{rule}") from None
        _check_range(var, converted[pname], shown, where)
    return MappingProxyType(converted)
