"""The catalogue of quadfmu's own FMUs: one entry per FMU, read by the build, the studies
and the CLI.

Each entry names the FMU (its file ``NAME.fmu`` and its slave class ``NAME``), the module
of its thin slave script, its role in the paper's diagram (``plant``, ``trajectory``,
``position``, ``attitude``) and, for the controllers, the key that ``--position`` /
``--attitude`` swap it in by. FMUs of one role have the same ports (docs/ports.md), so an
assembly swaps one for another by file name alone.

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
    """

    name: str
    module: str
    role: str = ""
    key: str | None = None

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
    FmuSpec("QuadrotorPlant", "plant_fmu.quadrotor_plant", "plant"),
    FmuSpec("Trajectory", "plant_fmu.trajectory_fmu", "trajectory"),
    FmuSpec("PositionASMC", "controller_fmu.position_asmc", "position", "asmc"),
    FmuSpec("AttitudeMFISMC", "controller_fmu.attitude_mfismc", "attitude", "mfismc"),
    FmuSpec("PositionPID", "controller_fmu.position_pid", "position", "pid"),
    FmuSpec("PositionBS", "controller_fmu.position_bs", "position", "bs"),
    FmuSpec("PositionSMC", "controller_fmu.position_smc", "position", "smc"),
    FmuSpec("AttitudePID", "controller_fmu.attitude_pid", "attitude", "pid"),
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
