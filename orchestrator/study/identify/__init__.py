"""Algorithm 1: model-free identification of the MFISMC's F1 and G (docs/experiments.md,
Identification).

The paper's approximate attitude model is ẋ4 = F1·x_l + G·u with
x_l = [φ, θ, ψ, p, q, r]. Algorithm 1 is an outer loop of whole experiments:

* experiment 0 flies with a stabilising controller (the attitude PID), since the
  paper's random F(0), G(0) in [0, 1] would command torques about 100× too large;
* from experiment i's record, ẋ4 is regressed on z = [x_l, M_applied] by least
  squares, Θ = lstsq(Z, Ẋ) = [F1 G]ᵀ;
* experiment i + 1 flies the AttitudeMFISMC with the F1, G of experiment i;
* the loop stops when ‖[F1 G](i+1) − [F1 G](i)‖_F / ‖[F1 G](i+1)‖_F ≤ ε, or after
  ``max_iter`` MFISMC experiments.

Sample alignment (docs/timing.md, The record). Row k of the master's record holds the states at t_k
(``plant.phi_m`` …, ``plant.p_m`` …) and the interval outputs of step k
(``plant.Mx_act`` …, ``plant.saturated``), i.e. the torque the plant actually
applied over [t_k, t_{k+1}). The regression pairs row k's x_l and applied torque
with the forward difference (r_{k+1} − r_k)/h of the measured rates: with the torque
held over the step, that difference is the step's mean ẋ4, so the sign term's
switching every step does not smear two inputs into one sample (a central difference
does, docs/experiments.md, Identification). Rows whose ``saturated`` flag is 1 (a rotor
clipped: the applied torque is not the commanded one, and the allocation is nonlinear)
are dropped, and the last row (NaN interval columns) has no forward difference.

Numbering: experiment 0 is the initial (PID) experiment; iteration i ≥ 1 is the i-th
MFISMC experiment, flown with experiment i − 1's estimate. Experiment i's own
regression is [F1 G](i), and the change reported for iteration i compares it with
[F1 G](i − 1).

The modules: :mod:`.options` (:class:`IdentifyOptions` and the paper's constants),
:mod:`.regression` (the pure regression and its checks), :mod:`.algorithm` (the loop
of experiments), :mod:`.report` (``identify.md``, the figure, the JSON files and the
defaults file), :mod:`.verb` (the ``quadfmu identify`` verb).
"""

from orchestrator.study.identify.algorithm import (
    IdentifyResult,
    Iteration,
    experiment_flight,
    identify,
)
from orchestrator.study.identify.options import (
    DEFAULTS_FILE,
    DEFAULTS_RELATIVE,
    PAPER_J,
    PAPER_NOISE_STD,
    IdentifyCommand,
    IdentifyOptions,
)
from orchestrator.study.identify.regression import (
    COND_MAX,
    IdentificationError,
    Samples,
    check_G,
    least_squares,
    physics_check,
    regressors,
    relative_change,
)
from orchestrator.study.identify.report import (
    defaults_text,
    plot_iterations,
    report_md,
    source_line,
    summary,
    update_defaults,
    write_outputs,
    write_partial,
)
from orchestrator.study.identify.verb import cmd_identify, command_line, register

__all__ = [
    "COND_MAX",
    "DEFAULTS_FILE",
    "DEFAULTS_RELATIVE",
    "IdentificationError",
    "IdentifyCommand",
    "IdentifyOptions",
    "IdentifyResult",
    "Iteration",
    "PAPER_J",
    "PAPER_NOISE_STD",
    "Samples",
    "check_G",
    "cmd_identify",
    "command_line",
    "defaults_text",
    "experiment_flight",
    "identify",
    "least_squares",
    "physics_check",
    "plot_iterations",
    "regressors",
    "register",
    "relative_change",
    "report_md",
    "source_line",
    "summary",
    "update_defaults",
    "write_outputs",
    "write_partial",
]
