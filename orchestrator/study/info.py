"""``quadfmu info``: the ports, units, parameters and defaults of an FMU
(:func:`orchestrator.cosim.info.describe`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from orchestrator.study.verbs import usage_error


@dataclass(frozen=True)
class InfoOptions:
    """Which FMU ``quadfmu info`` describes.

    Attributes
    ----------
    fmu : str
        The path of an .fmu, or a packaged FMU's name (``quadfmu fmus`` lists them).
    """

    fmu: str


def run(options: InfoOptions, stop=None) -> int:
    """Print the FMU's description; returns the exit status (2: no such FMU, or not one)."""
    from orchestrator.cosim.description import FMUFormatError
    from orchestrator.cosim.info import describe
    from orchestrator.study.common import FMU_DIR

    path = Path(options.fmu)
    if not path.exists() and (FMU_DIR / path).exists():
        path = FMU_DIR / path
    if not path.exists() and (FMU_DIR / f"{options.fmu}.fmu").exists():
        path = FMU_DIR / f"{options.fmu}.fmu"
    if not path.exists():
        return usage_error(f"no FMU at {options.fmu} (nor in {FMU_DIR})")
    if not path.is_file():
        return usage_error(f"{path}: a folder, not an .fmu file")
    try:
        text = describe(path)
    except (FMUFormatError, OSError) as e:
        return usage_error(str(e))
    print(text)
    return 0


def cmd_info(args, stop=None) -> int:
    """Run ``quadfmu info`` from its argument."""
    return run(InfoOptions(fmu=args.fmu), stop=stop)


def register(subparsers) -> None:
    """Add the ``info`` verb."""
    i = subparsers.add_parser("info", help="ports, units, parameters and defaults of an FMU")
    i.add_argument("fmu", help="path to an .fmu, or a packaged FMU's name (quadfmu fmus)")
    i.set_defaults(func=cmd_info)
