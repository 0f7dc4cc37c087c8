"""The settings of ``quadfmu compare`` and what every flight of it shares.

:class:`CompareOptions` is the one source of the verb's defaults and help texts (its
:func:`~orchestrator.study.verbs.option` fields become the CLI options);
:class:`Job` is one flight of the comparison.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

from orchestrator.fmubuild.catalogue import BASELINES, by_key
from orchestrator.study.common import PAPER_ASSEMBLY, PAPER_NOISE_STD, Flight
from orchestrator.study.executor import ExecutorOptions
from orchestrator.study.verbs import option

SCENARIOS = ("nominal", "mass-20")
#: start of the "steady" RMS columns, s (after the climb to the circle's start)
STEADY_AFTER = 5.0
#: smallest settling band, rad (0.2°; see CompareOptions)
SETTLE_FLOOR = math.radians(0.2)
PLANT_MASS = 1.5
G = 9.81
ANGLES = ("phi", "theta", "psi")
AXES = ("x", "y", "z")

#: the columns a comparison run records (every metric needs only these)
RECORD = (
    "trajectory.*",
    "plant.x", "plant.y", "plant.z", "plant.phi", "plant.theta", "plant.psi",
    "plant.p", "plant.q", "plant.r", "plant.*_act", "plant.saturated",
    "position.T", "position.phid", "position.thetad",
    "attitude.Mx", "attitude.My", "attitude.Mz",
)  # fmt: skip
RECORD_ASMC = (*RECORD, "position.Fhat_*")

#: table rows: key -> (label, position FMU key, position parameters)
CONTROLLERS = {
    "asmc-paper": ("ASMC, preset paper", "asmc", {"preset": 0}),
    "asmc-active": ("ASMC, preset active", "asmc", {"preset": 1}),
    "asmc-active-noadapt": ("ASMC, preset active, adapt = 0", "asmc",
                            {"preset": 1, "adapt": 0}),
    **{k: (by_key("position", k).title, k, {}) for k in BASELINES},  # the catalogue's
}
#: the paper's Table 2 column of each of our rows (orchestrator.study.report.PAPER_TABLE2)
PAPER_KEY = {"asmc-paper": "proposed", "asmc-active": "proposed", **{k: k for k in BASELINES}}



@dataclass(frozen=True)
class CompareOptions:
    """Settings of one comparison (the fields with a ``help`` are the CLI's options).

    Attributes
    ----------
    out : str
        Output folder.
    seeds : int
        RBF seeds per ASMC preset (0 … seeds−1).
    noise : bool
        Also fly the measurement-noise case (Fig. 7).
    scenario : {"nominal", "mass-20"}
    m_nom_believed : float
        Controllers' mass estimate in ``mass-20``, kg.
    noise_std : float
        Attitude measurement noise of ``--noise``, rad.
    t_end : float or None
        End time (None: the assembly's, 100 s).
    settle_frac, settle_floor : float
        Settling band: ``max(settle_frac·|e(0)|, settle_floor)`` (rad). The floor, 0.2°,
        sits above the MFISMC's residual error against the *raw* set-points (about 0.16°
        peaks along the circle: the tracking differentiator's lag behind the position
        controller's command), which 2 % of a 6° initial error (0.12°) is not.
    ss_window : float
        Steady-state window at the end of the flight, s.
    plot_every : int
        Decimation of the signals returned for the figures.
    assembly, fmu_dir : str or None
    workers : int or None
        Worker processes of the flights (None: one per core; 1: in this process).
    scheduler : str or None
        Address of a running Dask scheduler to run the flights on instead.
    """

    out: str = option(help="output folder (default: new folder in results/)")
    seeds: int = option(3, help="RBF seeds per ASMC preset")
    noise: bool = option(False, help="also fly the measurement-noise case of Fig. 7")
    scenario: str = option("nominal", choices=SCENARIOS,
                           help="mass-20: controllers believe m_nom = 1.2 kg, plant 1.5 kg")
    m_nom_believed: float = 1.2
    noise_std: float = option(PAPER_NOISE_STD,
                              help="attitude measurement noise std of --noise, rad")
    t_end: float | None = option(None, type=float, help="end time, s (default: 100)")
    settle_frac: float = 0.02
    settle_floor: float = SETTLE_FLOOR
    ss_window: float = 20.0
    plot_every: int = 10
    assembly: str = option(str(PAPER_ASSEMBLY), help="assembly file")
    fmu_dir: str | None = option(None, type=str,
                                 help="where to find the FMUs (default: the assembly's, then the "
                                      "packaged ones)")
    workers: int | None = option(None, type=int,
                                 help="worker processes (default: one per core; 1: in this "
                                      "process)")
    scheduler: str | None = option(None, type=str, metavar="ADDRESS",
                                   help="run the flights on a running Dask scheduler "
                                        "(tcp://HOST:PORT) instead of local processes")

    def __post_init__(self):
        ExecutorOptions(workers=self.workers, scheduler=self.scheduler)  # checks both
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario={self.scenario!r}: choose one of {', '.join(SCENARIOS)}")
        if self.seeds < 1 or self.plot_every < 1:
            raise ValueError("seeds and plot_every must be >= 1")
        if not (self.m_nom_believed > 0 and self.noise_std >= 0 and self.ss_window > 0):
            raise ValueError("m_nom_believed and ss_window must be > 0, noise_std >= 0")

    def as_written(self) -> dict:
        """The settings as ``compare.json`` records them (where the flights ran is not a
        setting of the study: ``scheduler`` is left out)."""
        d = asdict(self)
        d.pop("scheduler")
        return d


@dataclass(frozen=True)
class Job:
    """One flight of the comparison (picklable); the analysis settings are the
    :class:`CompareOptions` ones (:func:`~orchestrator.study.compare.flights.jobs_for`)."""

    key: str
    group: str  # "table", "attitude" or "noise"
    attitude: str
    seed: int
    flight: Flight
    settle_frac: float
    settle_floor: float
    ss_window: float
    plot_every: int
    extra: Mapping = field(default_factory=dict)

