"""The settings of ``quadfmu tune-baselines``: flights, knobs, placeholders and options.

The flights (:data:`TUNING_FLIGHT`, :data:`CHECK_FLIGHT`), the searched knobs
(:data:`KNOBS`), the hand-picked starting gains (:data:`PLACEHOLDERS`) and
:class:`TuneOptions`, the one source of the verb's defaults and help texts (its
:func:`~orchestrator.study.verbs.option` fields become the CLI options).
:mod:`orchestrator.study.tune_baselines` describes the procedure.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from orchestrator.fmubuild.catalogue import BASELINES
from orchestrator.resources import controller_data
from orchestrator.study.executor import ExecutorOptions
from orchestrator.study.verbs import option

#: the committed gains file (read by the baseline laws)
GAINS_FILE = controller_data("baseline_gains.json")
#: the baselines tuned, the catalogue's (orchestrator.fmubuild.catalogue.BASELINES)
LAWS = BASELINES
#: unit of the penalties (module docstring), far above any flown J
PENALTY = 10.0

#: the tuning flight's overrides of the paper assembly (module docstring)
TUNING_FLIGHT = {
    "trajectory.shape": 2,
    "trajectory.radius": 0.5,
    "trajectory.period": 30.0,
    "trajectory.cz": 1.0,
    "trajectory.vz": 0.15,
    "trajectory.psi_amp": 0.5,
    "plant.x0": 0.35,
    "plant.y0": 0.15,
    "plant.z0": 0.7,
    "plant.phi0": -0.05,
    "plant.theta0": 0.08,
    "plant.psi0": -0.1,
    "plant.d1_phase": 0.0,
}
RECORD = ("trajectory.xd", "trajectory.yd", "trajectory.zd", "plant.x", "plant.y", "plant.z")

#: the stability check: from the tuning flight's initial state, hover at a point 1 m
#: away (0.6, -0.48, 0.64) m, psi_c = 0.2 rad; it must be within CHECK_TOL of it over the
#: last second of CHECK_T_END
CHECK_FLIGHT = {
    **{k: v for k, v in TUNING_FLIGHT.items() if k.startswith("plant.")},
    "trajectory.shape": 3,
    "trajectory.cx": 0.95,
    "trajectory.cy": -0.33,
    "trajectory.cz": 1.34,
    "trajectory.psi_c": 0.2,
}
CHECK_T_END = 5.0
CHECK_TOL = 0.05


@dataclass(frozen=True)
class Knob:
    """One searched quantity: the gain fields it sets, its time exponent and axis group.

    Attributes
    ----------
    name : str
    fields : tuple of str
        Gain fields set to the knob's value (x and y share one knob).
    power : int
        n of the unit s⁻ⁿ (or m·s⁻ⁿ): time-scaling by s multiplies the gain by sⁿ
        (0: not scaled by the grid).
    group : {"xy", "z"}
        Which grid factor scales it.
    """

    name: str
    fields: tuple
    power: int
    group: str


def _k(name, power):
    stem, grp = name.rsplit("_", 1)
    fields = (f"{stem}_x", f"{stem}_y") if grp == "xy" else (f"{stem}_z",)
    return Knob(name, fields, power, grp)


KNOBS = {
    "pid": tuple(_k(n, p) for n, p in (("kp_xy", 2), ("kd_xy", 1), ("ki_xy", 3),
                                       ("i_max_xy", 0), ("kp_z", 2), ("kd_z", 1),
                                       ("ki_z", 3), ("i_max_z", 0))),
    "bs": tuple(_k(n, p) for n, p in (("c1_xy", 1), ("c2_xy", 1), ("c1_z", 1), ("c2_z", 1))),
    "smc": tuple(_k(n, p) for n, p in (("lam_xy", 1), ("k_xy", 2), ("phi_xy", 1),
                                       ("lam_z", 1), ("k_z", 2), ("phi_z", 1))),
}  # fmt: skip


#: Hand-picked starting gains of every baseline (documented in the laws' docstrings):
#: triple poles at −ω for the PID (kd = 3ω, kp = 3ω², ki = ω³), ω = 2 rad/s in x, y and
#: 3 rad/s in z; the same bandwidths for BS (c1 = c2 = ω) and SMC (λ = ω, k/φ_b = 1.5ω
#: in x, y; 3.3ω in z). They live here, not in the laws, so that no process that flies
#: FMUs imports the FMUs' bundled package (docs/tools.md, Shared interpreter).
PLACEHOLDERS = {
    "pid": {"kp_x": 12.0, "kp_y": 12.0, "kp_z": 27.0, "kd_x": 6.0, "kd_y": 6.0, "kd_z": 9.0,
            "ki_x": 8.0, "ki_y": 8.0, "ki_z": 27.0,
            "i_max_x": 2.0, "i_max_y": 2.0, "i_max_z": 4.0},
    "bs": {"c1_x": 2.0, "c1_y": 2.0, "c1_z": 3.0, "c2_x": 2.0, "c2_y": 2.0, "c2_z": 3.0},
    "smc": {"lam_x": 2.0, "lam_y": 2.0, "lam_z": 3.0, "k_x": 1.5, "k_y": 1.5, "k_z": 3.0,
            "phi_x": 0.5, "phi_y": 0.5, "phi_z": 0.3},
}


def placeholders(law: str) -> dict:
    """The hand-picked starting gains of a baseline (every gain field of its file entry)."""
    if law not in PLACEHOLDERS:
        raise ValueError(f"unknown baseline {law!r}: choose one of {', '.join(LAWS)}")
    return dict(PLACEHOLDERS[law])



def _grid_text(grid) -> str:
    return ",".join(f"{s:g}" for s in grid)


def _grid_value(text: str) -> tuple:
    return tuple(float(s) for s in text.split(","))


@dataclass(frozen=True)
class TuneOptions:
    """Settings of one tuning run (the fields with a ``help`` are the CLI's options).

    Attributes
    ----------
    out : str
        Output folder.
    laws : tuple of str
        Baselines to tune (keys of :data:`KNOBS`).
    t_end : float
        Tuning-flight horizon, s.
    grid : tuple of float
        Bandwidth factors of stage 1 (each of s_xy, s_z); must contain 1.
    fev_per_knob : int
        Nelder–Mead budget per knob (stage 2).
    update_defaults : bool
        Rewrite :data:`GAINS_FILE` with the result.
    fmu_dir : str or None
    workers : int or None
        Worker processes of the flights (None: one per core; 1: in this process).
    gains_file : str
        The committed gains file (compared against; rewritten by ``update_defaults``).
    scheduler : str or None
        Address of a running Dask scheduler to run the flights on instead.
    """

    out: str = option(help="output folder (default: new folder in results/)")
    laws: tuple = option(LAWS, flag="--baselines", nargs="+", choices=LAWS, to_cli=list,
                         from_cli=tuple, help="baselines to tune")
    t_end: float = option(15.0, help="tuning-flight horizon, s")
    grid: tuple = option((0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0), type=_grid_value,
                         to_cli=_grid_text,
                         help="bandwidth factors of stage 1 (comma-separated, must include 1)")
    fev_per_knob: int = option(12, help="Nelder-Mead flights per searched gain")
    update_defaults: bool = option(
        False, help="rewrite src/controller_fmu/data/baseline_gains.json with the result")
    fmu_dir: str | None = option(None, type=str,
                                 help="where to find the FMUs (default: the assembly's, then the "
                                      "packaged ones)")
    workers: int | None = option(None, type=int,
                                 help="worker processes (default: one per core; 1: in this "
                                      "process)")
    gains_file: str = str(GAINS_FILE)
    scheduler: str | None = option(None, type=str, metavar="ADDRESS",
                                   help="run the flights on a running Dask scheduler "
                                        "(tcp://HOST:PORT) instead of local processes")

    def __post_init__(self):
        ExecutorOptions(workers=self.workers, scheduler=self.scheduler)  # checks both
        for law in self.laws:
            if law not in KNOBS:
                raise ValueError(f"unknown baseline {law!r}: choose from {', '.join(LAWS)}")
        if 1.0 not in self.grid or any(not (s > 0) for s in self.grid):
            raise ValueError(f"grid={self.grid!r}: factors must be > 0 and include 1.0")
        if not (self.t_end > 0) or self.fev_per_knob < 1:
            raise ValueError("t_end must be > 0 and fev_per_knob >= 1")

    def as_written(self) -> dict:
        """The settings as ``tuning.json`` records them (where the flights ran is not a
        setting of the procedure: ``scheduler`` is left out)."""
        d = asdict(self)
        d.pop("scheduler")
        return d
