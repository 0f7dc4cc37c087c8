"""The values a run exchanges: one float64 buffer of every Real output, one list of the
typed ones, and the index arrays that move them to inputs (built before anything is
instantiated)."""

from __future__ import annotations

import numpy as np
from fmpy.fmi2 import fmi2Real

from orchestrator.cosim.system.checks import CheckedAssembly

__all__ = ["Exchange"]


class Exchange:
    """Where every exchanged output lives.

    Real outputs live in one float64 buffer (the hot path: each instance's
    ``fmi2GetReal`` writes straight into its slice, :meth:`output_array`); Integer,
    Enumeration, Boolean and String outputs in one Python list, :attr:`typed_values`.

    Attributes
    ----------
    values : numpy.ndarray
        A float64 view on the buffer.
    typed_values : list
    index, typed_index : dict
        (component, output) to its position in ``values``, resp. ``typed_values``.
    in_index : dict
        Component to the positions in ``values`` of the sources of its Real inputs.
    real_outputs, typed_outputs : dict
        Component to its exchanged (connected or recorded) outputs of each kind.
    """

    def __init__(self, checked: CheckedAssembly):
        names = checked.assembly.component_names
        self.real_outputs = {n: tuple(o for o in checked.outputs[n]
                                      if checked.type_of(n, o) == "Real") for n in names}
        self.typed_outputs = {n: tuple(o for o in checked.outputs[n]
                                       if checked.type_of(n, o) != "Real") for n in names}
        self.offsets: dict[str, int] = {}
        self.index: dict[tuple[str, str], int] = {}
        self.typed_index: dict[tuple[str, str], int] = {}
        for name in names:
            self.offsets[name] = len(self.index)
            for out in self.real_outputs[name]:
                self.index[(name, out)] = len(self.index)
            for out in self.typed_outputs[name]:
                self.typed_index[(name, out)] = len(self.typed_index)
        total = len(self.index)
        self.buffer = (fmi2Real * max(total, 1))()
        self.values = np.ctypeslib.as_array(self.buffer)[:total]
        self.typed_values: list = [None] * len(self.typed_index)
        self.real_inputs = {
            name: tuple(i for i, _, _ in checked.sources[name]
                        if checked.type_of(name, i) == "Real")
            for name in names
        }
        self.in_index = {
            name: np.array([self.index[(s, o)] for i, s, o in checked.sources[name]
                            if checked.type_of(name, i) == "Real"], dtype=np.intp)
            for name in names
        }

    def output_array(self, name: str):
        """A ctypes view of the component's slice of the shared output buffer (None when
        it has no exchanged Real output)."""
        n = len(self.real_outputs[name])
        if not n:
            return None
        return (fmi2Real * n).from_buffer(self.buffer, self.offsets[name] * 8)
