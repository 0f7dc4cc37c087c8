"""``quadfmu sweep``: Monte Carlo robustness studies and parameter sweeps on Dask.

Modules: :mod:`.model` and :mod:`.parse` (the study file), :mod:`.sampling` (draws),
:mod:`.plan` (checks against the FMUs, one spec per run), :mod:`.fmucache` (the FMUs
as digest-keyed bytes on the workers), :mod:`.runone` (one run in a worker),
:mod:`.journal` (runs.csv, runs.parquet), :mod:`.report` (report.md, figures),
:mod:`.verb` (the command). The executor is :mod:`orchestrator.study.executor`.
"""

from orchestrator.study.sweep.verb import cmd_sweep, register

__all__ = ["cmd_sweep", "register"]
