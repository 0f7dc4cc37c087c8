"""The options of Algorithm 1 (:class:`IdentifyOptions`), of its verb
(:class:`IdentifyCommand`), and the paper's constants.

Every default and every ``--help`` text of ``quadfmu identify`` is a field here
(:func:`orchestrator.study.verbs.option`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from orchestrator.resources import controller_data
from orchestrator.study.common import FMU_DIR, PAPER_ASSEMBLY, PAPER_NOISE_STD
from orchestrator.study.executor import ExecutorOptions
from orchestrator.study.metrics import DEFAULT_ROLES, Roles
from orchestrator.study.verbs import option

#: the paper's Table 1 inertias Jx, Jy, Jz (kg m^2); G should approach diag(1/J)
PAPER_J = (1.745e-2, 1.745e-2, 3.175e-2)
#: std of the measured-attitude noise of the paper's Fig. 7 (variance 2.5e-5 rad^2)

DEFAULTS_RELATIVE = Path("src") / "controller_fmu" / "data" / "mfismc_defaults.json"
#: the file itself: in a checkout ``DEFAULTS_RELATIVE``, in an installed copy its copy
DEFAULTS_FILE = controller_data(DEFAULTS_RELATIVE.name)


@dataclass(frozen=True)
class IdentifyOptions:
    """Options of Algorithm 1; each default is the field's.

    Attributes
    ----------
    t1 : float
        Length T1 of each experiment, s (a multiple of the assembly's step).
    eps : float
        Stop when the relative change of [F1 G] is ≤ eps.
    max_iter : int
        At most this many MFISMC experiments after experiment 0.
    noise : bool
        Measurement noise on: the plant's ``noise_std`` and ``noise_std_rate`` are set
        to :attr:`noise_std` and :attr:`noise_std_rate`, with ``seed`` = :attr:`seed`
        + experiment number.
    noise_std, noise_std_rate : float
        Noise standard deviations (rad, rad/s) used when :attr:`noise` is on; the
        default is the paper's Fig. 7 attitude noise, rate noise off.
    seed : int
        Base seed of the plant's noise generator.
    assembly : str
        The scenario: an assembly file (the paper's circle by default).
    params : tuple of (str, value) pairs
        Extra ``("component.parameter", value)`` overrides for every experiment.
    fmu_dir : str or None
        Folder of the FMUs (None: the assembly's, i.e. ``fmus/``).
    roles : Roles
        Component names in the assembly.
    workers : int
        Processes of the :class:`~orchestrator.study.executor.Executor` that flies the
        experiments (1: in this process). The experiments depend on each other and run
        one after another: more than one only moves them off this process.
    scheduler : str or None
        Address of a running Dask scheduler to fly the experiments on instead.
        Neither changes a result.

    Raises
    ------
    ValueError
        Naming the option, its value and the rule.
    """

    t1: float = option(20.0, "length T1 of each experiment, s (default {default})")
    eps: float = option(1e-2, "stop when the relative change of [F1 G] is <= eps "
                              "(default {default})")
    max_iter: int = option(8, "at most this many MFISMC iterations after the PID experiment "
                              "(default {default})")
    noise: bool = option(False, f"measurement noise on (attitude std {PAPER_NOISE_STD:g} rad, "
                                "paper Fig. 7)")
    noise_std: float = PAPER_NOISE_STD
    noise_std_rate: float = 0.0
    seed: int = 1
    assembly: str = option(str(PAPER_ASSEMBLY), "scenario assembly (default: the paper's circle)")
    params: tuple = ()
    fmu_dir: str | None = option(
        None, f"where to find the FMUs (default: the assembly's, {FMU_DIR.name}/)")
    roles: Roles = DEFAULT_ROLES
    workers: int = option(1, "processes that fly the experiments (default {default}: this "
                             "process; they run one after another)", metavar="N")
    scheduler: str | None = option(
        None, "fly the experiments on a running Dask scheduler (tcp://HOST:PORT, tls://...)",
        metavar="ADDRESS")

    def __post_init__(self):
        def bad(name, rule):
            return ValueError(f"option {name}={getattr(self, name)!r} is invalid: {rule}")

        for name in ("t1", "eps", "noise_std", "noise_std_rate"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise bad(name, "it must be a finite number")
            object.__setattr__(self, name, float(v))
        if self.t1 <= 0:
            raise bad("t1", "it must be > 0 s")
        if self.eps <= 0:
            raise bad("eps", "it must be > 0")
        if self.noise_std < 0 or self.noise_std_rate < 0:
            raise bad("noise_std" if self.noise_std < 0 else "noise_std_rate", "it must be >= 0")
        for name, lo in (("max_iter", 1), ("seed", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise bad(name, f"it must be an integer >= {lo}")
            object.__setattr__(self, name, int(v))
        if not isinstance(self.noise, bool):
            raise bad("noise", "it must be True or False")
        object.__setattr__(self, "assembly", str(self.assembly))
        if self.fmu_dir is not None:
            object.__setattr__(self, "fmu_dir", str(self.fmu_dir))
        if isinstance(self.params, Mapping):
            object.__setattr__(self, "params", tuple(self.params.items()))
        try:
            pairs = tuple((str(k), v) for k, v in self.params)
        except (TypeError, ValueError):
            raise bad("params", "it must be a sequence of ('component.parameter', value) "
                      "pairs") from None
        object.__setattr__(self, "params", pairs)
        if not isinstance(self.roles, Roles):
            raise bad("roles", "it must be an orchestrator.study.metrics.Roles")
        ExecutorOptions(workers=self.workers, scheduler=self.scheduler)  # checks both

    def inertia(self) -> tuple[float, float, float]:
        """Jx, Jy, Jz of the scenario: :data:`PAPER_J` unless overridden in ``params``."""
        over = dict(self.params)
        return tuple(
            float(over.get(f"{self.roles.plant}.J{a}", j))
            for a, j in zip("xyz", PAPER_J, strict=True)
        )


@dataclass(frozen=True)
class IdentifyCommand:
    """How ``quadfmu identify`` runs and what it writes besides ``--out``.

    Attributes
    ----------
    out : str or None
        Output folder (None: a new folder under ``results/``).
    update_defaults : bool
        Rewrite the defaults file with the result when the run converged.
    defaults_file : str or None
        The file ``update_defaults`` rewrites (None: :data:`DEFAULTS_FILE`).
    """

    out: str | None = option(None, "output folder (default: new folder in results/)")
    update_defaults: bool = option(
        False, f"rewrite {DEFAULTS_RELATIVE.as_posix()} (or --defaults-file) with the result, "
               "only if the run converged (then rebuild the FMUs and commit)")
    defaults_file: str | None = option(
        None, f"with --update-defaults: the file to rewrite instead of "
              f"{DEFAULTS_RELATIVE.as_posix()} (e.g. a copy, to try the update without "
              "touching the tracked file)", metavar="FILE")
