"""``quadfmu regress``: every FMU alone against recorded inputs and reference outputs.

For each of the eight FMUs, ``tests/data/regress/`` holds ``<FMU>_in.csv`` (the FMU's
inputs, recorded from a short closed-loop run, so they are realistic) and ``<FMU>_ref.csv``
(its outputs when run alone on those inputs), with ``manifest.json`` (step, duration,
parameters, columns, tolerances). A check runs each FMU through ``fmpy.simulate_fmu``, as a
user of another tool would, each in its own process (fmpy deletes its extraction folder
after ``simulate_fmu``, and a second FMU in the same process would find the shared bundled
package gone), and reports the first signal and time that differ.

``quadfmu regress --update`` regenerates everything: four closed-loop runs of 2 s at 1 ms
(Gauss-Seidel, the paper's diagram with each controller; plant measurement noise on, seed
fixed) give the inputs, written every 5 ms; then every FMU is run alone by fmpy on the
inputs read back from the CSV, and its outputs at the CSV's times become the reference.

How fmpy 0.3 feeds a co-simulation FMU (``fmpy.simulation.simulateCS`` and ``Input``),
which makes the references reproducible:

* it steps at ``output_interval`` (always given: otherwise it picks its own step,
  docs/tools.md, Output interval of simulate_fmu), computing communication points as
  ``start + n*h`` (no accumulation), and records the outputs after initialisation and
  after every step (row n: values after step n-1);
* before each ``doStep(t_n, h)`` (and once in initialisation mode, at t0) it sets every
  continuous Real input to the linear interpolation of the input table at t_n: exactly the
  table's value where t_n is one of its times (the CSV's times are written as ``k*h`` with
  17 significant digits, so they match fmpy's t_n bit for bit), linear in between, the
  first value before the table and the last after it;
* repeated time stamps would be input events (the step would be cut there), and
  parameters given as ``start_values`` are set before initialisation. The CSVs have no
  repeated times.

Modules: :mod:`~orchestrator.study.regress.worker` (the CSV format and one FMU through
fmpy; run as a script, ``python -I worker.py JOB.json OUT.npz``, it imports only numpy and
fmpy: that is the worker each check starts, and it never imports a quadfmu package),
:mod:`~orchestrator.study.regress.references` (the checks and ``--update``; which FMU is
fed from which run follows the FMU catalogue, :mod:`orchestrator.fmubuild.catalogue`) and
:mod:`~orchestrator.study.regress.verb` (the CLI verb).
"""

from orchestrator.study.regress.references import (
    ATOL,
    CASES,
    DATA,
    MANIFEST,
    REPO,
    RTOL,
    RUN_PARAMS,
    RUNS,
    STRIDE,
    T_END,
    WORKER_SCRIPT,
    H,
    cases_of,
    check_all,
    compare,
    job_for,
    load_manifest,
    record_inputs,
    run_alone,
    update,
)
from orchestrator.study.regress.verb import RegressOptions, cmd_regress, register, run
from orchestrator.study.regress.worker import BUNDLED, read_csv, simulate_alone, write_csv

__all__ = [
    "ATOL", "BUNDLED", "CASES", "DATA", "H", "MANIFEST", "REPO", "RTOL", "RUN_PARAMS", "RUNS",
    "STRIDE", "T_END", "WORKER_SCRIPT", "RegressOptions", "cases_of", "check_all",
    "cmd_regress", "compare", "job_for", "load_manifest", "read_csv", "record_inputs",
    "register", "run", "run_alone",
    "simulate_alone", "update", "write_csv",
]
