"""``quadfmu export-ssp``: write an assembly (and its FMUs) as an SSP 1.0 archive.

``quadfmu simulate --assembly FILE.ssp`` runs such an archive, or one written by another
tool (:func:`orchestrator.cosim.system.ssp_reader.read_ssp`; the supported subset is in
``docs/ssp.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from orchestrator.study.common import PAPER_ASSEMBLY
from orchestrator.study.verbs import add_options, option, options_from_args

if TYPE_CHECKING:  # the CLI's parser is built without loading the master
    from orchestrator.cosim.master import RunOptions


@dataclass(frozen=True)
class ExportSspOptions:
    """What ``quadfmu export-ssp`` writes.

    Attributes
    ----------
    out : str
        The .ssp file to write.
    assembly : str
        Assembly TOML or SSP.
    position, attitude : str or None
        Role swaps (a key of the catalogue or an FMU file; None: the assembly's).
    request : RunOptions or None
        ``--t-end``, ``--step``, ``--ordering``, ``--fmu-dir`` and the ``--set`` bindings
        (``params``), written into the archive (None: the assembly's).
    """

    out: str = option(help="the .ssp file to write", required=True)
    assembly: str = option(str(PAPER_ASSEMBLY), "assembly TOML or SSP (default: "
                           "assemblies/paper.toml)")
    position: str | None = None
    attitude: str | None = None
    request: RunOptions | None = None


def run(options: ExportSspOptions, stop=None) -> int:
    """Write the assembly, with the swaps and overrides applied, as an SSP; returns the exit
    status (2: a usage error, nothing written)."""
    from orchestrator.cosim.master import RunOptions
    from orchestrator.cosim.system.errors import AssemblyError
    from orchestrator.cosim.system.load import load_assembly
    from orchestrator.cosim.system.ssp_writer import write_ssp
    from orchestrator.study.verbs import apply_swaps, usage_error

    request = options.request or RunOptions()
    try:
        a = load_assembly(options.assembly, fmu_dir=request.fmu_dir, check=False)
        a = apply_swaps(a, options.position, options.attitude)
        if request.params:
            a = a.with_parameters(request.params)
        a = a.with_experiment(t_end=request.t_end, step=request.step,
                              ordering=request.ordering)
        out = write_ssp(a, Path(options.out))
    except (ValueError, OSError, AssemblyError) as exc:
        return usage_error(str(exc))
    order = " -> ".join(a.experiment.order) if a.experiment.order else "none"
    print(f"wrote {out} ({len(a.components)} components, {len(a.links())} connections, "
          f"{a.experiment.ordering}, order {order})")
    return 0


def cmd_export_ssp(args, stop=None) -> int:
    """Run ``quadfmu export-ssp`` from its flags."""
    from orchestrator.study.verbs import run_options_from_args, usage_error

    try:
        options = options_from_args(ExportSspOptions, args, position=args.position,
                                    attitude=args.attitude,
                                    request=run_options_from_args(args))
    except ValueError as exc:
        return usage_error(str(exc))
    return run(options, stop=stop)


def register(subparsers) -> None:
    """Add the ``export-ssp`` verb."""
    p = subparsers.add_parser(
        "export-ssp", help="write an assembly and its FMUs as an SSP 1.0 archive",
        description="Write the assembly as an SSP 1.0 archive: SystemStructure.ssd "
                    "(components, connectors, connections, parameter bindings; step, "
                    "ordering and Gauss-Seidel order as an org.quadfmu annotation) and the "
                    "FMUs under resources/. Run it with 'quadfmu simulate --assembly FILE.ssp'.",
    )
    from orchestrator.study.verbs import add_run_arguments

    add_options(p, ExportSspOptions, skip=("out",))
    add_options(p, ExportSspOptions, skip=("assembly",))
    add_run_arguments(p, set_help="bind a parameter (repeatable)")
    p.set_defaults(func=cmd_export_ssp)
