"""``quadfmu compare``: the paper's comparison (Table 2, Figs. 3, 5–7), flown alike for all.

Every position controller flies the paper's scenario (the assembly's 100 s circle, the
paper's initial state and d1) with the same attitude controller (MFISMC), the same step
and the same metrics (:func:`orchestrator.study.metrics.compute`):

* PositionASMC with both presets (docs/controllers.md, Presets), preset 0 ``paper`` and
  1 ``active``, each over several RBF seeds (mean ± sd), and the baselines PID, BS and
  SMC (their default parameters: the tuned gains of ``baseline_gains.json``,
  ``quadfmu tune-baselines``);
* RMS e_x, e_y, e_z beside the paper's Table 2, control effort ∫‖M‖dt and
  ∫|T − m g|dt (applied values, true mass), chattering (total variation of the commanded
  M per second), rotor-saturated steps after 1 s and, for the ASMC, the network's
  estimate F̂ (max |F̂| after 1 s, mean F̂_z over the last 20 s);
* the attitude comparison of Figs. 5–6: MFISMC against the attitude PID, both under the
  ASMC (preset ``paper``, seed 0); per angle, on the raw set-points (docs/experiments.md,
  Attitude errors): settling time (:func:`settling_time`), steady-state error (mean |e|
  over the last :attr:`CompareOptions.ss_window` s), overshoot (:func:`overshoot`);
* ``--noise``: the same two attitude controllers with measured attitude noise
  (``plant.noise_std``, default 0.005 rad, i.e. variance 2.5e-5 rad², Fig. 7): maximum
  attitude errors and overshoot;
* ``--scenario mass-20``: every position controller believes ``m_nom = 1.2`` kg while
  the plant has 1.5 kg, with an extra row, ASMC ``active`` with adaptation off
  (``position.adapt = 0``), so the network's contribution shows.

Runs are independent and run on worker processes (:class:`~orchestrator.study.executor.
Executor`: a local cluster of ``--workers`` processes, or a Dask scheduler at
``--scheduler``); each worker computes the metrics at full rate and returns them with
decimated signals for the figures.

Modules: :mod:`~orchestrator.study.compare.options` (the settings, the one source of the
CLI's defaults and help), :mod:`~orchestrator.study.compare.flights` (the flights and
their figures of merit), :mod:`~orchestrator.study.compare.tables` (the tables' rows),
:mod:`~orchestrator.study.compare.report` and :mod:`~orchestrator.study.compare.figures`
(what is written), :mod:`~orchestrator.study.compare.run` (:func:`compare`),
:mod:`~orchestrator.study.compare.verb` (the CLI verb) and
:func:`~orchestrator.study.verbs.option` (CLI options from a dataclass).
"""

from orchestrator.study.compare.figures import (
    plot,
)
from orchestrator.study.compare.flights import (
    attitude_summary,
    jobs_for,
    overshoot,
    run_job,
    settling_time,
    steady_state_error,
)
from orchestrator.study.compare.options import (
    ANGLES,
    AXES,
    CONTROLLERS,
    PAPER_KEY,
    PLANT_MASS,
    RECORD,
    RECORD_ASMC,
    SCENARIOS,
    SETTLE_FLOOR,
    STEADY_AFTER,
    CompareOptions,
    G,
    Job,
)
from orchestrator.study.compare.report import (
    gains_note,
    markdown_table,
    mass_notes,
    ranking_notes,
    write_report,
    write_table,
    write_tables,
)
from orchestrator.study.compare.run import (
    compare,
)
from orchestrator.study.compare.tables import (
    ATT_COLUMNS,
    ATT_HEADERS,
    NOISE_COLUMNS,
    NOISE_HEADERS,
    TABLE2_COLUMNS,
    TABLE2_HEADERS,
    attitude_rows,
    baseline_gains_flown,
    mean_sd,
    ranking,
    table2_rows,
)
from orchestrator.study.compare.verb import (
    register,
)

__all__ = [
    "ANGLES",
    "ATT_COLUMNS",
    "ATT_HEADERS",
    "AXES",
    "CONTROLLERS",
    "CompareOptions",
    "G",
    "Job",
    "NOISE_COLUMNS",
    "NOISE_HEADERS",
    "PAPER_KEY",
    "PLANT_MASS",
    "RECORD",
    "RECORD_ASMC",
    "SCENARIOS",
    "SETTLE_FLOOR",
    "STEADY_AFTER",
    "TABLE2_COLUMNS",
    "TABLE2_HEADERS",
    "attitude_rows",
    "attitude_summary",
    "baseline_gains_flown",
    "compare",
    "gains_note",
    "jobs_for",
    "markdown_table",
    "mass_notes",
    "mean_sd",
    "overshoot",
    "plot",
    "ranking",
    "ranking_notes",
    "register",
    "run_job",
    "settling_time",
    "steady_state_error",
    "table2_rows",
    "write_report",
    "write_table",
    "write_tables",
]
