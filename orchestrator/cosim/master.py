"""The fixed-step co-simulation master (SPEC §7).

Timing
------
* Communication points t_k = t0 + k*h are computed from the integer k, never by adding
  floats; N = round((t_end - t0)/h) and a t_end that is not t0 + N*h (to 1e-9
  relative) is refused. A component with ``every = n`` steps when k % n == 0, with
  step n*h (N must be a multiple of n); between its steps its outputs hold.
* Start: instantiate all, fmi2SetupExperiment(t0, t_N), set the parameters, enter and
  exit initialisation mode, read every output once and transfer it to the inputs once,
  then step.
* Gauss-Seidel: the components step in the assembly's ``order``; just before a
  component's doStep its inputs are set from the current values of their sources (so
  a component later in the order sees outputs already updated in this step), and its
  outputs are read right after its doStep.
* Jacobi: every component's inputs are set from the values of the last exchange, all
  step, then all outputs are read. Links out of components whose outputs are values at
  t_{k+1} (plant, trajectory) add no delay; each hop out of a component with interval
  outputs (a controller) adds one step.
* Each step costs, per component, one fmi2SetReal (none without connected inputs), one
  fmi2DoStep and one fmi2GetReal (none when no output is connected or recorded), on
  preallocated ctypes arrays; values move through one float64 buffer holding every
  component's outputs, with preindexed ``take``.
* Any status other than fmi2OK, and any Python-level failure, raises
  :class:`SimulationError`; every instance is terminated and freed on every path.

Record
------
A structured float64 array, fields ``time`` then ``component.output`` (in the order of
the assembly's ``[record]`` patterns; by default every Real output of every component in
file order). Row k (k = 0 ... N-1) is at t_k: every output that is a value at an
instant (not in the FMU's quadfmu ``Timing`` annotation) holds its value at t_k, read
after step k-1 (after initialisation for k = 0); every interval output holds its value
read after step k, i.e. what describes [t_k, t_{k+1}). Row N is at t_N with the final
values and NaN in the interval columns. For a component with ``every = n > 1`` the
record shows what the exchange saw: its outputs change at its own steps and hold
between them (an instant output read after its step at k, a value at t_{k+n}, appears
from row k+1 on).

A failed run's :attr:`SimulationError.result` holds rows 0 ... k for a failure in step
k: row k carries the values at t_k and NaN interval columns (step k did not complete).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy.fmi2 import fmi2Real

from orchestrator.cosim.assembly import Assembly, CheckedAssembly, check_assembly
from orchestrator.cosim.fmu import FMUError, FMUInstance, format_failure
from orchestrator.cosim.load import load_assembly
from orchestrator.cosim.record import shift_interval_columns

__all__ = ["RunOptions", "SimulationError", "prepare", "record_dtype", "run", "simulate"]

_PROGRESS_BLOCK = 1000


class SimulationError(RuntimeError):
    """A co-simulation that stopped on an FMU's status or a Python-level failure.

    Attributes
    ----------
    component : str or None
        The component (FMU instance) concerned.
    call : str
        The FMI call (``"fmi2DoStep"`` ...) or the master's phase.
    time : float or None
        Simulation time.
    variable : str or None
        The variable, when known (parameters).
    reason : str
        The FMU's logged reason, or the Python error.
    result : numpy.ndarray
        The structured record of the rows reached (see the module docstring).
    """

    def __init__(
        self,
        message: str,
        result: np.ndarray,
        component: str | None = None,
        call: str = "",
        time: float | None = None,
        variable: str | None = None,
        reason: str = "",
    ):
        super().__init__(message)
        self.result = result
        self.component = component
        self.call = call
        self.time = time
        self.variable = variable
        self.reason = reason


@dataclass(frozen=True)
class RunOptions:
    """Overrides applied to an assembly before a run (None: keep the assembly's).

    Attributes
    ----------
    params : Mapping[str, object] or None
        ``{"component.parameter": value}``.
    t_end, dt : float or None
        End time and base step h.
    ordering : str or None
        ``"gauss-seidel"`` or ``"jacobi"``.
    fmu_dir : str or PathLike or None
        Folder of the FMU files.
    record : sequence of str or None
        Record patterns (``"plant.*"``, ``"position.T"``).
    progress : bool
        Show a tqdm bar on stderr.
    """

    params: Mapping[str, object] | None = None
    t_end: float | None = None
    dt: float | None = None
    ordering: str | None = None
    fmu_dir: str | os.PathLike | None = None
    record: Sequence[str] | None = None
    progress: bool = False


def prepare(assembly: Assembly | str | os.PathLike, options: RunOptions) -> CheckedAssembly:
    """Load (if a path), apply the overrides and check an assembly; nothing is instantiated.

    Returns
    -------
    CheckedAssembly

    Raises
    ------
    AssemblyError
    """
    if not isinstance(assembly, Assembly):
        assembly = load_assembly(Path(assembly), fmu_dir=options.fmu_dir, check=False)
    elif options.fmu_dir is not None:
        assembly = assembly.with_fmu_dir(options.fmu_dir)
    if options.params:
        assembly = assembly.with_parameters(options.params)
    if options.t_end is not None or options.dt is not None or options.ordering is not None:
        assembly = assembly.with_experiment(
            t_end=options.t_end, step=options.dt, ordering=options.ordering
        )
    if options.record is not None:
        assembly = assembly.with_record(options.record)
    return check_assembly(assembly)


def run(
    assembly: Assembly | str | os.PathLike,
    params: Mapping[str, object] | None = None,
    t_end: float | None = None,
    dt: float | None = None,
    ordering: str | None = None,
    fmu_dir: str | os.PathLike | None = None,
    record: Sequence[str] | None = None,
    progress: bool = False,
) -> np.ndarray:
    """Run an assembly and return its record.

    Parameters
    ----------
    assembly : Assembly, str or PathLike
        An assembly, or the path of an assembly file.
    params : Mapping[str, object], optional
        Parameter overrides, ``{"plant.m": 1.2}``.
    t_end, dt : float, optional
        End time and base communication step h.
    ordering : {"gauss-seidel", "jacobi"}, optional
    fmu_dir : str or PathLike, optional
        Folder of the FMU files.
    record : sequence of str, optional
        Record patterns, replacing the assembly's.
    progress : bool
        Show a tqdm progress bar on stderr (updated every 1000 steps).

    Returns
    -------
    numpy.ndarray
        Structured array, fields ``time`` and ``component.output`` (module docstring).

    Raises
    ------
    AssemblyError
        Before any FMU is instantiated.
    SimulationError
        With ``.result`` holding the rows recorded so far.
    """
    options = RunOptions(params, t_end, dt, ordering, fmu_dir, record, progress)
    return simulate(prepare(assembly, options), progress=progress)


def record_dtype(checked: CheckedAssembly) -> np.dtype:
    """The structured dtype of a run's record: ``time`` then ``component.output``."""
    fields = [("time", np.float64)] + [(f"{c}.{o}", np.float64) for c, o in checked.columns]
    return np.dtype(fields)


class _Failure(Exception):
    """An FMI status other than OK in the hot loop (converted to SimulationError)."""

    def __init__(self, index: int, call: str, status: int):
        super().__init__(call)
        self.index = index
        self.call = call
        self.status = status


def _progress_bar(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, file=sys.stderr, unit="step", mininterval=0.5)


class _Layout:
    """Buffers and index arrays of one run (built before anything is instantiated)."""

    def __init__(self, checked: CheckedAssembly):
        self.checked = checked
        names = checked.assembly.component_names
        offsets, total = {}, 0
        for name in names:
            offsets[name] = total
            total += len(checked.outputs[name])
        self.offsets = offsets
        self.buffer = (fmi2Real * max(total, 1))()
        self.values = np.ctypeslib.as_array(self.buffer)[:total]
        index = {
            (name, out): offsets[name] + i
            for name in names
            for i, out in enumerate(checked.outputs[name])
        }
        self.in_index = {
            name: np.array([index[(s, o)] for _, s, o in checked.sources[name]], dtype=np.intp)
            for name in names
        }
        self.rec_index = np.array([index[c] for c in checked.columns], dtype=np.intp)
        self.interval_cols = np.array(
            [1 + j for j, c in enumerate(checked.columns) if checked.is_interval(*c)],
            dtype=np.intp,
        )
        self.dtype = record_dtype(checked)
        self.rec = np.empty((checked.n_steps + 1, 1 + len(checked.columns)), dtype=np.float64)

    def output_array(self, name: str):
        """A ctypes view of the component's slice of the shared output buffer."""
        n = len(self.checked.outputs[name])
        if not n:
            return None
        return (fmi2Real * n).from_buffer(self.buffer, self.offsets[name] * 8)

    def result(self, rows: int, copy: bool) -> np.ndarray:
        """Finish rows 0 ... rows-1 (time column, interval shift) as a structured array."""
        checked = self.checked
        rec = self.rec[:rows]
        if copy:
            rec = rec.copy()
        rec[:, 0] = checked.t_start + np.arange(rows, dtype=np.float64) * checked.step
        shift_interval_columns(rec, self.interval_cols)
        return rec.view(self.dtype).reshape(rows)


def simulate(checked: CheckedAssembly, progress: bool = False) -> np.ndarray:
    """Run a checked assembly (see the module docstring for the timing).

    Parameters
    ----------
    checked : CheckedAssembly
        From :func:`orchestrator.cosim.assembly.check_assembly` or :func:`prepare`.
    progress : bool
        Show a tqdm bar on stderr.

    Returns
    -------
    numpy.ndarray
        The structured record.

    Raises
    ------
    SimulationError
    """
    layout = _Layout(checked)
    assembly = checked.assembly
    order = checked.order
    t0, h, n_steps = checked.t_start, checked.step, checked.n_steps
    every = {c.name: c.every for c in assembly.components}
    rows = 0  # record rows taken so far
    k = 0
    where: list = [None, "instantiation", t0]  # component, call, time (outside the loop)
    instances: dict[str, FMUInstance] = {}
    try:
        with ExitStack() as stack:
            for comp in assembly.components:
                name = comp.name
                where[0] = name
                instances[name] = stack.enter_context(
                    FMUInstance(
                        name,
                        checked.infos[name],
                        inputs=[i for i, _, _ in checked.sources[name]],
                        outputs=checked.outputs[name],
                        output_array=layout.output_array(name),
                    )
                )
            for phase in ("setup", "parameters", "enter", "exit", "get", "set"):
                for name in order:
                    where[0], where[1] = name, phase
                    inst = instances[name]
                    if phase == "setup":
                        inst.setup_experiment(t0, checked.t_end)
                    elif phase == "parameters":
                        inst.set_parameters(checked.parameters[name])
                    elif phase == "enter":
                        inst.enter_initialization_mode()
                    elif phase == "exit":
                        inst.exit_initialization_mode()
                    elif phase == "get":
                        inst.get_outputs(t0)
                    else:  # the single initial transfer
                        layout.values.take(layout.in_index[name], out=inst.in_values)
                        inst.set_inputs(t0)
            where[0], where[1] = None, "step"

            # -- plans: one tuple of per-component entries per phase k % period ----------
            period = math.lcm(*every.values())
            entries = []
            for i, name in enumerate(order):
                inst = instances[name]
                entries.append((
                    inst.component, inst.n_in, inst.in_vr, inst.in_array,
                    layout.in_index[name], inst.in_values, inst.set_real, inst.do_step_raw,
                    every[name] * h, inst.get_real, inst.n_out, inst.out_vr, inst.out_array,
                    i, every[name],
                ))
            plans = tuple(
                tuple(e[:-1] for e in entries if phase % e[-1] == 0) for phase in range(period)
            )
            gets = tuple(
                tuple((e[0], e[9], e[10], e[11], e[12], e[13]) for e in plan if e[10])
                for plan in plans
            )
            vtake = layout.values.take
            rec_rows = layout.rec[:, 1:]
            rec_index = layout.rec_index
            jacobi = checked.ordering == "jacobi"
            bar = _progress_bar(n_steps, progress)
            block = _PROGRESS_BLOCK if bar is not None else max(n_steps, 1)
            try:
                for k0 in range(0, n_steps, block):
                    k1 = min(k0 + block, n_steps)
                    if jacobi:
                        for k in range(k0, k1):
                            vtake(rec_index, None, rec_rows[k], "clip")
                            rows = k + 1
                            t = t0 + k * h
                            phase = k % period
                            for (comp, n_in, in_vr, in_arr, in_idx, in_view, set_real,
                                 do_step, step, _g, _no, _ovr, _oarr, i) in plans[phase]:
                                if n_in:
                                    vtake(in_idx, None, in_view, "clip")
                                    status = set_real(comp, in_vr, n_in, in_arr)
                                    if status:
                                        raise _Failure(i, "fmi2SetReal", status)
                                status = do_step(comp, t, step, 1)
                                if status:
                                    raise _Failure(i, "fmi2DoStep", status)
                            for comp, get_real, n_out, out_vr, out_arr, i in gets[phase]:
                                status = get_real(comp, out_vr, n_out, out_arr)
                                if status:
                                    raise _Failure(i, "fmi2GetReal", status)
                    else:
                        for k in range(k0, k1):
                            vtake(rec_index, None, rec_rows[k], "clip")
                            rows = k + 1
                            t = t0 + k * h
                            for (comp, n_in, in_vr, in_arr, in_idx, in_view, set_real,
                                 do_step, step, get_real, n_out, out_vr, out_arr,
                                 i) in plans[k % period]:
                                if n_in:
                                    vtake(in_idx, None, in_view, "clip")
                                    status = set_real(comp, in_vr, n_in, in_arr)
                                    if status:
                                        raise _Failure(i, "fmi2SetReal", status)
                                status = do_step(comp, t, step, 1)
                                if status:
                                    raise _Failure(i, "fmi2DoStep", status)
                                if n_out:
                                    status = get_real(comp, out_vr, n_out, out_arr)
                                    if status:
                                        raise _Failure(i, "fmi2GetReal", status)
                    if bar is not None:
                        bar.update(k1 - k0)
            except _Failure as failure:
                # inside the `with`: the instance learns of Error/Fatal before it is freed
                name = order[failure.index]
                raise instances[name].error(failure.call, failure.status, t0 + k * h) from None
            finally:
                if bar is not None:
                    bar.close()
            vtake(rec_index, None, rec_rows[n_steps], "clip")
            rows = n_steps + 1
    except FMUError as exc:
        raise _simulation_error(layout, rows, exc, t0) from exc
    except Exception as exc:
        in_loop = where[1] == "step"
        time = t0 + k * h if in_loop else where[2]
        reason = f"{type(exc).__name__}: {exc}"
        component = where[0]
        message = format_failure(component or "master", f"master ({where[1]})", None, time,
                                 None, reason)
        raise SimulationError(
            message, layout.result(rows, copy=True), component, where[1], time, None, reason
        ) from exc
    return layout.result(rows, copy=False)


def _simulation_error(
    layout: _Layout, rows: int, exc: FMUError, t_start: float
) -> SimulationError:
    time = t_start if exc.time is None else exc.time
    message = format_failure(exc.component, exc.call, exc.status, time, exc.variable,
                             exc.reason)
    return SimulationError(
        message,
        layout.result(rows, copy=True),
        component=exc.component,
        call=exc.call,
        time=time,
        variable=exc.variable,
        reason=exc.reason,
    )
