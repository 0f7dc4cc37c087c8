"""Declare every FMU variable once: name, unit, description and start value.

An FMU script lists its inputs, outputs and parameters as tuples of
:class:`Var`; :class:`fmu_base.slave.QuadSlave` registers them with
pythonfmu and the build (``orchestrator.fmubuild.build``) reads the same tuples to
write units and descriptions into modelDescription.xml, so no variable is
spelled twice.

Array parameters (``F1[1,1]`` ... ``F1[3,6]``) are declared once with a
``shape``; :func:`expand` turns them into FMI scalar names (1-based, row
major) and the law receives them as one flat tuple.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from itertools import product


@dataclass(frozen=True)
class Var:
    """One FMU variable (or an array of them).

    Parameters
    ----------
    name : str
        FMI name; for arrays the base name (``F1``).
    unit : str
        SI unit string (``"m"``, ``"rad/s"``, ``"1"`` for dimensionless).
    description : str
        One line for modelDescription.xml.
    start : float or int or tuple
        Start value; a tuple (flat, row major) for arrays.
    type : str
        ``"Real"`` or ``"Integer"``.
    shape : tuple of int
        ``()`` for a scalar, ``(n,)`` or ``(n, m)`` for arrays.
    interval : bool
        Outputs only. False: the value after doStep(t_k, h) is a value at
        t_{k+1} (states, references). True: it describes the interval
        [t_k, t_{k+1}) (commands held over the step, applied torques, rotor
        speeds, ``saturated``); the master records it in row k
        (docs/timing.md#interval-and-instant-outputs).
    """

    name: str
    unit: str
    description: str
    start: float | int | tuple = 0.0
    type: str = "Real"
    shape: tuple = ()
    interval: bool = False

    def __post_init__(self):
        if self.type not in ("Real", "Integer"):
            raise ValueError(f"Var {self.name}: type={self.type!r} must be 'Real' or 'Integer'")
        n = size(self.shape)
        if self.shape and (not isinstance(self.start, tuple) or len(self.start) != n):
            raise ValueError(
                f"Var {self.name}: start must be a tuple of {n} values for shape {self.shape}"
            )

    def scalar_names(self) -> tuple[str, ...]:
        """FMI scalar names of this variable (one for a scalar)."""
        if not self.shape:
            return (self.name,)
        ranges = [range(1, d + 1) for d in self.shape]
        return tuple(f"{self.name}[{','.join(map(str, idx))}]" for idx in product(*ranges))

    def scalar_starts(self) -> tuple:
        return self.start if self.shape else (self.start,)


def size(shape: tuple) -> int:
    n = 1
    for d in shape:
        n *= d
    return n


def expand(variables) -> list[tuple[str, Var, int]]:
    """Scalar view of declared variables: ``(fmi_name, var, flat_index)``."""
    out = []
    for v in variables:
        for i, name in enumerate(v.scalar_names()):
            out.append((name, v, i))
    return out


#: one :class:`Var` object per distinct declaration (see :func:`shared`)
_SHARED: dict = {}


def shared(v: Var) -> Var:
    """The one :class:`Var` equal to ``v`` (the first made), so a re-run declaration keeps none.

    pythonfmu 0.7.0 re-executes an FMU script's code at every ``fmi2Instantiate`` and
    keeps a reference to each class so made (docs/fmu-host-contract.md#resources): the
    class body's declarations would be kept too, about 10 KB per instantiation for the
    plant. With the declarations shared, a re-run class body allocates no new ``Var``
    for good. The key tells ``0.0`` from ``-0.0`` (``repr`` of the start value).
    """
    key = (v.name, v.unit, v.description, repr(v.start), v.type, v.shape, v.interval)
    return _SHARED.setdefault(key, v)


def real_var(name, unit, description, start=0.0, shape=(), interval=False) -> Var:
    """A Real variable (scalar, or an array with ``shape``); see :class:`Var`."""
    return shared(Var(name, unit, description, start, "Real", shape, interval))


def integer_var(name, description, start=0, unit="1") -> Var:
    """A scalar Integer variable; see :class:`Var`."""
    return shared(Var(name, unit, description, start, "Integer", ()))


def parameter_var(cls, name, unit, description, shape=None) -> Var:
    """The field ``name`` of the parameter dataclass ``cls`` as an FMU parameter.

    The start value is the field's default, so no default is written twice; an ``int``
    default makes an Integer, a ``float`` a Real, a tuple a Real array (of ``shape``,
    default one dimension of the tuple's length).
    """
    default = {f.name: f.default for f in fields(cls)}[name]
    if isinstance(default, tuple):
        return real_var(name, unit, description, default, shape or (len(default),))
    if isinstance(default, int) and not isinstance(default, bool):
        return integer_var(name, description, default, unit)
    return real_var(name, unit, description, float(default))


def parameter_vars(cls, rows) -> tuple[Var, ...]:
    """:func:`parameter_var` for each ``(name, unit, description)`` row, in order."""
    return tuple(parameter_var(cls, *row) for row in rows)
