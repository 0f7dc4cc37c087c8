"""The options of ``quadfmu simulate``: one run request and what the verb adds to it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from orchestrator.study.common import PAPER_ASSEMBLY
from orchestrator.study.verbs import option

if TYPE_CHECKING:  # the CLI's parser is built without loading the master
    from orchestrator.cosim.master import RunOptions


@dataclass(frozen=True)
class SimulateOptions:
    """What ``quadfmu simulate`` runs and where it writes.

    Attributes
    ----------
    assembly : str
        A TOML or .ssp file, or a packaged assembly's name.
    out : str or None
        The output folder (None: a new folder under ``results/``).
    position, attitude : str or None
        Role swaps: a key of the catalogue or an FMU file (None: the assembly's).
    request : RunOptions or None
        The run request: ``--t-end``, ``--step``, ``--ordering``, ``--fmu-dir`` and the
        ``--set`` overrides in ``params`` (None: ``RunOptions()``, the assembly's
        settings); the verb records every output and shows progress itself.
    """

    assembly: str = option(str(PAPER_ASSEMBLY), "assembly: a TOML or .ssp file, or a "
                           "packaged one's name (paper, open_loop; `quadfmu fmus` lists "
                           "them); default: paper")
    out: str | None = option(None, "output folder (default: new folder in results/)")
    position: str | None = None
    attitude: str | None = None
    request: RunOptions | None = None
