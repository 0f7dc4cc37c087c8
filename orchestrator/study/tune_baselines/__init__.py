"""``quadfmu tune-baselines``: one documented tuning procedure for every position baseline.

The paper gives no gains for its position baselines (PID, backstepping, SMC), so every
baseline is tuned here by the same procedure, on a flight that is **not** the scored one
(docs/experiments.md, Baseline tuning), to the same metric as the comparison:

Tuning flight (:data:`TUNING_FLIGHT`)
    The upward spiral (trajectory ``shape = 2``: radius 0.5 m, period 30 s, climbing at
    0.15 m/s from z = 1 m, ψd = 0.5·sin(ωt)), which excites z too; the plant starts at
    (0.35, 0.15, 0.7) m, (φ, θ, ψ) = (−0.05, 0.08, −0.1) rad, an error of
    (0.15, −0.15, 0.3) m from the spiral's start, and d1 has phase 0 rad (the paper's
    circle: 0.55 m below its start, phase 50 rad). Attitude loop: the MFISMC, as in the
    comparison. Horizon :attr:`TuneOptions.t_end` (default 15 s), step 1 ms.
Stability check (:data:`CHECK_FLIGHT`)
    Before the tuning flight, every gain set must close the loop on a 1 m hover step
    (trajectory ``shape = 3``) from the tuning flight's initial state to
    (0.95, −0.33, 1.34) m: it must be within :data:`CHECK_TOL` = 5 cm of the point over
    the last second of :data:`CHECK_T_END` = 5 s, **without saturating a rotor**. Without
    it, the short spiral (initial error 0.36 m) rewards gains so high that a 1 m error
    demands more thrust than the rotors give (4·b·w_max² = 44 N): a saturated rotor set
    leaves the attitude loop without torque and, depending on the initial attitude, the
    vehicle is lost (prototype: tuned gains that passed the step from one initial
    attitude lost the vehicle from (±0.1, ±0.1, ±0.1) rad). Commanded vertical
    accelerations below −g are as dangerous: the thrust/attitude extraction
    (docs/controllers.md, Thrust and angle extraction: T = ‖u1‖, the tilt clipped) then
    commands a large thrust with the vehicle upright.
    No saturation on the step keeps a baseline in the regime its design assumes, and
    was robust to the initial attitude in every case tried.
Metric
    J = sqrt(rms_ex² + rms_ey² + rms_ez²) over the whole tuning flight (m). Penalties,
    far above any flown score and graded, so the search is pushed away from instability:
    a check step that fails at t scores ``PENALTY·(3 − t/CHECK_T_END)``, one that does
    not arrive ``PENALTY·(2 + min(d, 1 m))``, one that saturates a rotor in n steps
    ``PENALTY·(1 + min(n/1000, 1))``, a tuning flight that fails at t
    ``PENALTY·(2 − t/t_end)``.
Knobs
    x and y share their gains (the vehicle and both flights are symmetric in x, y); z
    has its own. PID: kp, kd, ki and the integrator clamp ``i_max``; BS: c1, c2; SMC:
    λ, k, φ_b. Every knob is searched in log space.
Stage 1: bandwidth grid
    Starting from the law's hand-picked placeholders, the x–y and the z gains are
    time-scaled by s_xy and s_z (a gain of unit s⁻ⁿ, or m·s⁻ⁿ, is multiplied by sⁿ:
    every closed-loop pole of the nominal model moves by the factor s; the PID's clamp
    ``i_max``, an authority, is not scaled) over the grid
    :attr:`TuneOptions.grid`² (default 0.5 … 4, i.e. up to 4× the placeholders'
    bandwidth: strong enough gains are covered). The grid contains s = (1, 1), the
    placeholders.
Stage 2: Nelder–Mead
    ``scipy.optimize.minimize(method="Nelder-Mead")`` on the log-knobs from the best grid
    point, initial simplex steps ln 2 per knob, bounds of 1/100 to 1000 times the
    placeholders, a fixed budget of :attr:`TuneOptions.fev_per_knob` evaluations per knob.
Stage 3: selection and check
    The best evaluated gains (which passed the check) are kept only if they beat the
    placeholders' raw score (the tuning flight alone, no check: the placeholders are
    not excused by failing the check) *and*, flown on the same flight for twice the
    horizon, still beat them (a guard against a slow divergence the short horizon
    hides). Otherwise the placeholders are kept: a baseline is never detuned.

Everything is deterministic (deterministic flights, deterministic optimiser, results in
job order), so a rerun reproduces the gains. Grid flights run on worker processes
(:class:`~orchestrator.study.executor.Executor`: ``--workers`` local processes or a Dask
scheduler at ``--scheduler``); the baselines' Nelder–Mead searches run side by side, one
worker each.

Only ``--update-defaults`` rewrites the committed ``src/controller_fmu/data/
baseline_gains.json`` (which the baseline laws read for their defaults, so the FMUs'
default parameters are the tuned gains once the FMUs are rebuilt); every run writes its
result under ``--out`` and reports how it differs from the committed gains.

Modules: :mod:`~orchestrator.study.tune_baselines.options` (the flights, knobs,
placeholders and settings: the one source of the CLI's defaults and help),
:mod:`~orchestrator.study.tune_baselines.flights` (scoring one gain set, Nelder–Mead),
:mod:`~orchestrator.study.tune_baselines.procedure` (:func:`run`, the three stages),
:mod:`~orchestrator.study.tune_baselines.report` (tuning.md, the figure) and
:mod:`~orchestrator.study.tune_baselines.verb` (the CLI verb).
"""

from orchestrator.study.tune_baselines.flights import (
    check_step,
    evaluate,
    gains_from_knobs,
    knobs_of,
    nelder_mead,
    scaled,
    score,
)
from orchestrator.study.tune_baselines.options import (
    CHECK_FLIGHT,
    CHECK_T_END,
    CHECK_TOL,
    GAINS_FILE,
    KNOBS,
    LAWS,
    PENALTY,
    PLACEHOLDERS,
    RECORD,
    TUNING_FLIGHT,
    Knob,
    TuneOptions,
    placeholders,
)
from orchestrator.study.tune_baselines.procedure import (
    gains_file_text,
    run,
    stage_grid,
    stage_nelder_mead,
    stage_select,
    write_gains,
)
from orchestrator.study.tune_baselines.report import (
    plot_convergence,
    write_report,
)
from orchestrator.study.tune_baselines.verb import (
    register,
)

__all__ = [
    "CHECK_FLIGHT",
    "CHECK_TOL",
    "CHECK_T_END",
    "GAINS_FILE",
    "KNOBS",
    "Knob",
    "LAWS",
    "PENALTY",
    "PLACEHOLDERS",
    "RECORD",
    "TUNING_FLIGHT",
    "TuneOptions",
    "check_step",
    "evaluate",
    "gains_file_text",
    "gains_from_knobs",
    "knobs_of",
    "nelder_mead",
    "placeholders",
    "plot_convergence",
    "register",
    "run",
    "scaled",
    "score",
    "stage_grid",
    "stage_nelder_mead",
    "stage_select",
    "write_gains",
    "write_report",
]
