"""The catalogue of quadfmu's own FMUs: one entry per FMU, read by the build, the studies
and the CLI.

Each entry names the FMU (its file ``NAME.fmu`` and its slave class ``NAME``), the module
of its thin slave script, its role in the paper's diagram (``plant``, ``trajectory``,
``position``, ``attitude``), the module of its pure law and, for the controllers, the key
that ``--position`` / ``--attitude`` swap it in by, whether it is the paper's proposed
controller or a position baseline, and its title in tables. FMUs of one role have the same
ports (docs/ports.md), so an assembly swaps one for another by file name alone.

Every list the studies and the tests use is derived here: the controller keys
(:data:`POSITION_KEYS`, :data:`ATTITUDE_KEYS`), the position baselines
(:data:`BASELINES`, which ``tune-baselines`` tunes and ``compare`` ranks), the proposed
pair (:data:`PROPOSED`), the rows of the paper's Table 2 (:data:`TABLE2_KEYS`), the laws
(:data:`LAWS`) and the closed-loop runs of ``quadfmu regress`` (:func:`regress_runs`).
Adding a position controller is: its law (``src/controller_fmu/laws/``), its FMU class
(``src/controller_fmu/position_KEY.py``), one entry below and its section of
docs/controllers.md (docs/controllers.md, Adding a position controller, lists the
artefacts to regenerate).

This module is data only: it imports nothing of the bundled packages, so the studies can
read it without loading an FMU's code.
"""

from __future__ import annotations

from dataclasses import dataclass

#: the roles of the paper's diagram
ROLES = ("plant", "trajectory", "position", "attitude")


@dataclass(frozen=True)
class FmuSpec:
    """One FMU of the catalogue.

    Attributes
    ----------
    name : str
        FMU name: the file is ``name.fmu``, the slave class ``module.name``.
    module : str
        ``package.module`` of the FMU's slave script (under ``src/``).
    role : str
        One of :data:`ROLES` (empty for an FMU outside the paper's diagram).
    key : str or None
        CLI key of a controller (``--position KEY`` / ``--attitude KEY``); None for the
        plant and the trajectory.
    law : str
        ``package.module`` of the pure law the FMU wraps (it imports no pythonfmu).
    proposed : bool
        The paper's proposed controller of its role (ASMC, MFISMC).
    baseline : bool
        A position baseline of the paper's comparison (Table 2): tuned by
        ``tune-baselines``, flown with the proposed attitude controller by ``compare``.
    title : str
        How tables and reports name the controller (default: the key in capitals).
    """

    name: str
    module: str
    role: str = ""
    key: str | None = None
    law: str = ""
    proposed: bool = False
    baseline: bool = False
    title: str = ""

    def __post_init__(self):
        if self.role not in ROLES and self.role:
            raise ValueError(f"FmuSpec {self.name}: role {self.role!r} is not one of "
                             f"{', '.join(ROLES)}")
        if self.baseline and (self.role != "position" or self.proposed):
            raise ValueError(f"FmuSpec {self.name}: a baseline is a position controller "
                             "that is not the proposed one")
        if not self.title and self.key:
            object.__setattr__(self, "title", self.key.upper())

    @property
    def package(self) -> str:
        """The bundled package of the slave script."""
        return self.module.split(".")[0]

    @property
    def script_name(self) -> str:
        """The slave script's module name (the file the build copies)."""
        return self.module.split(".")[-1]

    @property
    def file_name(self) -> str:
        """The FMU's file name, ``NAME.fmu``."""
        return f"{self.name}.fmu"


#: every FMU of the project, in build order
FMUS = (
    FmuSpec("QuadrotorPlant", "plant_fmu.quadrotor_plant", "plant", law="plant_fmu.dynamics"),
    FmuSpec("Trajectory", "plant_fmu.trajectory_fmu", "trajectory",
            law="plant_fmu.trajectory"),
    FmuSpec("PositionASMC", "controller_fmu.position_asmc", "position", "asmc",
            law="controller_fmu.laws.asmc", proposed=True),
    FmuSpec("AttitudeMFISMC", "controller_fmu.attitude_mfismc", "attitude", "mfismc",
            law="controller_fmu.laws.mfismc", proposed=True),
    FmuSpec("PositionPID", "controller_fmu.position_pid", "position", "pid",
            law="controller_fmu.laws.pid", baseline=True),
    FmuSpec("PositionBS", "controller_fmu.position_bs", "position", "bs",
            law="controller_fmu.laws.backstepping", baseline=True),
    FmuSpec("PositionSMC", "controller_fmu.position_smc", "position", "smc",
            law="controller_fmu.laws.smc", baseline=True),
    FmuSpec("AttitudePID", "controller_fmu.attitude_pid", "attitude", "pid",
            law="controller_fmu.laws.pid"),
)


def by_name(name: str) -> FmuSpec:
    """The entry of FMU ``name`` (ValueError naming the known FMUs otherwise)."""
    for spec in FMUS:
        if spec.name == name:
            return spec
    raise ValueError(f"unknown FMU {name!r}; known: {', '.join(s.name for s in FMUS)}")


def of_role(role: str) -> tuple[FmuSpec, ...]:
    """The FMUs of one role, in catalogue order."""
    if role not in ROLES:
        raise ValueError(f"unknown role {role!r}; choose one of {', '.join(ROLES)}")
    return tuple(s for s in FMUS if s.role == role)


def files_by_key(role: str) -> dict[str, str]:
    """``{CLI key: file name}`` of a controller role (``position`` or ``attitude``)."""
    return {s.key: s.file_name for s in of_role(role) if s.key is not None}


#: ``--position`` keys -> FMU file (asmc, pid, bs, smc)
POSITION_FMUS = files_by_key("position")
#: ``--attitude`` keys -> FMU file (mfismc, pid)
ATTITUDE_FMUS = files_by_key("attitude")


def by_key(role: str, key: str) -> FmuSpec:
    """The controller of ``role`` swapped in by ``key`` (ValueError naming the keys)."""
    for spec in of_role(role):
        if spec.key == key:
            return spec
    keys = ", ".join(s.key for s in of_role(role) if s.key)
    raise ValueError(f"unknown {role} controller {key!r}; choose one of {keys}")


def proposed(role: str) -> FmuSpec:
    """The paper's proposed controller of ``role`` (``position`` or ``attitude``)."""
    (spec,) = (s for s in of_role(role) if s.proposed)
    return spec


#: ``--position`` keys, in catalogue order (asmc, pid, bs, smc)
POSITION_KEYS = tuple(POSITION_FMUS)
#: ``--attitude`` keys, in catalogue order (mfismc, pid)
ATTITUDE_KEYS = tuple(ATTITUDE_FMUS)
#: the paper's proposed pair of keys: (position, attitude) = (asmc, mfismc)
PROPOSED = (proposed("position").key, proposed("attitude").key)
#: the position baselines' keys, in catalogue order (pid, bs, smc)
BASELINES = tuple(s.key for s in of_role("position") if s.baseline)
#: the rows of the paper's Table 2: the proposed controller, then every baseline (each
#: baseline flies with the proposed attitude controller)
TABLE2_KEYS = ("proposed", *BASELINES)
#: the pure laws, one per module, in catalogue order (the attitude PID shares its module)
LAWS = tuple(dict.fromkeys(s.law for s in FMUS if s.law))


def table2_row(position_fmu: str, attitude_fmu: str) -> str | None:
    """The row of Table 2 that a (position FMU, attitude FMU) pair flew, by FMU names;
    None for a pair the paper did not fly (the paper flies every position controller with
    the proposed attitude controller)."""
    if attitude_fmu != proposed("attitude").name:
        return None
    for spec in of_role("position"):
        if spec.name == position_fmu and (spec.proposed or spec.baseline):
            return "proposed" if spec.proposed else spec.key
    return None


def regress_runs() -> dict[str, tuple[str, str]]:
    """The closed-loop runs of ``quadfmu regress`` that record every FMU's inputs:
    ``{run: (position key, attitude key)}``.

    ``paper`` flies the proposed pair; then one run per other position controller, named
    by its key, with the first attitude controller no earlier run flew (the proposed one
    when every one has flown): every FMU of the catalogue flies in some run.
    """
    runs = {"paper": PROPOSED}
    flown = {PROPOSED[1]}
    for spec in of_role("position"):
        if spec.key == PROPOSED[0] or spec.key is None:
            continue
        attitude = next((k for k in ATTITUDE_KEYS if k not in flown), PROPOSED[1])
        flown.add(attitude)
        runs[spec.key] = (spec.key, attitude)
    missing = [k for k in ATTITUDE_KEYS if k not in flown]
    if missing:  # more attitude controllers than position ones: they fly with the proposed
        for k in missing:
            runs[f"attitude-{k}"] = (PROPOSED[0], k)
    return runs
