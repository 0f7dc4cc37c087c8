"""One entry point for assembly files: the reader is chosen by the file's suffix.

``.ssp`` (an SSP archive, :mod:`.ssp_reader`) or anything else (a TOML assembly,
:mod:`.toml_reader`). Neither reader imports this module, so there is no cycle.
"""

from __future__ import annotations

import os
from pathlib import Path

from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.model import Assembly
from orchestrator.cosim.system.ssp_reader import load_ssp
from orchestrator.cosim.system.toml_reader import read_toml

__all__ = ["load_assembly"]


def load_assembly(
    path: str | os.PathLike, fmu_dir: str | os.PathLike | None = None, check: bool = True
) -> Assembly:
    """Read an assembly file, TOML or SSP, and (by default) check it against the FMUs.

    Parameters
    ----------
    path : str or PathLike
        A TOML assembly, or an SSP archive (suffix ``.ssp``); or the name of one of
        quadfmu's packaged assemblies (``"paper"``), when no file of that name exists
        (:func:`orchestrator.resources.assembly_file`).
    fmu_dir : str or PathLike, optional
        Look the FMUs up in this folder instead of the file's.
    check : bool
        Run :func:`orchestrator.cosim.system.checks.check_assembly` now (it reads the model
        descriptions; nothing is instantiated).

    Returns
    -------
    Assembly

    Raises
    ------
    AssemblyError
        On any error in the file or against the FMUs.
    """
    from orchestrator.resources import ResourceError, assembly_file

    try:
        path = assembly_file(path)
    except ResourceError as exc:
        raise AssemblyError(str(exc)) from None
    if Path(path).suffix.lower() == ".ssp":
        return load_ssp(path, fmu_dir=fmu_dir, check=check)
    return read_toml(path, fmu_dir=fmu_dir, check=check)
