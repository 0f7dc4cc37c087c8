"""The one step loop that drives a :class:`~.plan.Plan`, what a status other than OK does
in it, and where a run is (for the messages of failures).

The hot path allocates nothing and looks nothing up in a dict: every call, array and
index is bound before the first step (the plan's tuples, the record buffer's block).
"""

from __future__ import annotations

from collections.abc import Sequence

from orchestrator.cosim.algorithm.plan import Plan
from orchestrator.cosim.instance import FMUInstance
from orchestrator.cosim.observers.record_buffer import RecordBuffer
from orchestrator.cosim.registry import LOG_SEQ
from orchestrator.cosim.status import Status

__all__ = ["Cursor", "StepFailure", "StepInterrupted", "Statuses", "step_block"]

WARNING, DISCARD = Status.WARNING, Status.DISCARD


class Cursor:
    """Where a run is: the phase (``call``) and component of the start, the step ``k``
    reached in the loop and the rows recorded (``rows``)."""

    __slots__ = ("call", "component", "k", "rows", "time")

    def __init__(self, t0: float):
        self.component: str | None = None
        self.call = "instantiation"
        self.time = t0
        self.rows = 0
        self.k = 0

    def at(self, component: str | None, call: str) -> None:
        """Enter a phase of the start (``"setup"``, ``"get"`` ...) for a component."""
        self.component, self.call = component, call


class StepFailure(Exception):
    """An FMI status other than OK or Warning in the hot loop (from component ``index``)."""

    def __init__(self, index: int, call: str, status: int):
        super().__init__(call)
        self.index = index
        self.call = call
        self.status = status


class StepInterrupted(Exception):
    """The stop flag was seen at a step boundary (row ``k`` taken)."""


class Statuses:
    """What a status other than OK does in the hot loop: Warning goes on, the rest stops."""

    def __init__(self, instances: Sequence[FMUInstance]):
        self.instances = instances
        self.mark = 0  # LOG_SEQ before the step being run

    def __call__(self, index: int, call: str, status: int, time: float) -> None:
        if status == WARNING:
            self.instances[index].note_warning(call, time)
            return
        raise StepFailure(index, call, status)

    def ended(self, failure: StepFailure, inst: FMUInstance) -> bool:
        """Whether a doStep's Discard means the FMU ended the simulation itself:
        fmi2Terminated true and nothing logged at Error level or worse in that step."""
        if failure.call != "fmi2DoStep" or failure.status != DISCARD:
            return False
        if inst.logged_errors_since(self.mark):
            return False
        return inst.terminated()


def step_block(k0: int, k1: int, t0: float, h: float, plan: Plan, values,
               record: RecordBuffer, stop, on_status: Statuses, cursor: Cursor) -> None:
    """Steps k0 ... k1-1: take row k, stop if asked, then the plan's phase k % period.

    Raises
    ------
    StepInterrupted
        When ``stop.signal`` is set at a step boundary (row k is the last).
    StepFailure
        From ``on_status``.
    """
    vtake = values.take
    rec_rows = record.rec[:, 1:]
    base = record.base
    rec_index = record.rec_index
    typed_row = record.typed_row()
    period, steps, reads, propagate = plan.period, plan.steps, plan.reads, plan.propagate
    log_seq = LOG_SEQ
    k = k0
    try:
        for k in range(k0, k1):
            vtake(rec_index, None, rec_rows[k - base], "clip")
            if typed_row is not None:
                typed_row()
            if stop.signal:  # a step boundary: row k (values at t_k) is the last
                raise StepInterrupted
            on_status.mark = log_seq[0]
            t = t0 + k * h
            phase = k % period
            for (comp, sets, in_vr, n_in, in_arr, in_idx, in_view, set_real, do_step, step,
                 gets, get_real, out_vr, n_out, out_arr, i) in steps[phase]:
                if sets:
                    vtake(in_idx, None, in_view, "clip")
                    status = set_real(comp, in_vr, n_in, in_arr)
                    if status:
                        on_status(i, "fmi2SetReal", status, t)
                status = do_step(comp, t, step, 1)
                if status:
                    on_status(i, "fmi2DoStep", status, t)
                if gets:
                    status = get_real(comp, out_vr, n_out, out_arr)
                    if status:
                        on_status(i, "fmi2GetReal", status, t)
            for comp, get_real, out_vr, n_out, out_arr, i in reads[phase]:
                status = get_real(comp, out_vr, n_out, out_arr)
                if status:
                    on_status(i, "fmi2GetReal", status, t)
            if propagate is not None:
                propagate(t + h)
    finally:
        cursor.k, cursor.rows = k, k + 1
