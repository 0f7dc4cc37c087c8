"""``quadfmu simulate``: run an assembly; write result.csv, metrics.json, figures and
report.md.

Modules: :mod:`~orchestrator.study.simulate.options` (:class:`SimulateOptions`, the run
request with the role swaps and the output folder), :mod:`~orchestrator.study.simulate.run`
(:func:`run`: the record streamed to result.csv and teed for the report within
:data:`REPORT_BUDGET`, the figures, the run's info) and
:mod:`~orchestrator.study.simulate.verb` (the CLI verb).
"""

from orchestrator.study.simulate.options import SimulateOptions
from orchestrator.study.simulate.run import FIGURES, REPORT_BUDGET, Tee, check_out, run
from orchestrator.study.simulate.verb import cmd_simulate, register

__all__ = ["FIGURES", "REPORT_BUDGET", "SimulateOptions", "Tee", "check_out", "cmd_simulate",
           "register", "run"]
