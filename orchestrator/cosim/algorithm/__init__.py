"""The co-simulation algorithms: how the components of a run are started and stepped.

- :mod:`.exchange`: the buffer of exchanged values and its index arrays;
- :mod:`.ports`: typed inputs/outputs and the feedthrough propagation;
- :mod:`.start`: the initialisation sequence;
- :mod:`.plan`: Gauss-Seidel and Jacobi as plans (what each component does per phase);
- :mod:`.loop`: the one step loop that drives a plan, and the status handling in it.
"""

from orchestrator.cosim.algorithm.exchange import Exchange
from orchestrator.cosim.algorithm.loop import (
    Cursor,
    Statuses,
    StepFailure,
    StepInterrupted,
    step_block,
)
from orchestrator.cosim.algorithm.plan import Plan, gauss_seidel, jacobi, make_plan
from orchestrator.cosim.algorithm.start import initialise

__all__ = ["Cursor", "Exchange", "Plan", "Statuses", "StepFailure", "StepInterrupted",
           "gauss_seidel", "initialise", "jacobi", "make_plan", "step_block"]
