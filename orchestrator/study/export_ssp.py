"""``quadfmu export-ssp``: write an assembly (and its FMUs) as an SSP 1.0 archive.

``quadfmu simulate --assembly FILE.ssp`` runs such an archive, or one written by another
tool (:func:`orchestrator.cosim.system.ssp_reader.read_ssp`; the supported subset is in
``docs/ssp.md``).
"""

from __future__ import annotations

from pathlib import Path

from orchestrator.study.common import PAPER_ASSEMBLY


def cmd_export_ssp(args, stop=None) -> int:
    """Write the assembly, with the flags' swaps and overrides applied, as an SSP."""
    from orchestrator.cosim.system.errors import AssemblyError
    from orchestrator.cosim.system.load import load_assembly
    from orchestrator.cosim.system.ssp_writer import write_ssp
    from orchestrator.study.verbs import apply_swaps, run_options_from_args, usage_error

    try:
        request = run_options_from_args(args)
        a = load_assembly(args.assembly, fmu_dir=request.fmu_dir, check=False)
        a = apply_swaps(a, args.position, args.attitude)
        if request.params:
            a = a.with_parameters(request.params)
        a = a.with_experiment(t_end=request.t_end, step=request.step,
                              ordering=request.ordering)
        out = write_ssp(a, Path(args.out))
    except (ValueError, OSError, AssemblyError) as exc:
        return usage_error(str(exc))
    order = " -> ".join(a.experiment.order) if a.experiment.order else "none"
    print(f"wrote {out} ({len(a.components)} components, {len(a.links())} connections, "
          f"{a.experiment.ordering}, order {order})")
    return 0


def register(subparsers) -> None:
    """Add the ``export-ssp`` verb."""
    p = subparsers.add_parser(
        "export-ssp", help="write an assembly and its FMUs as an SSP 1.0 archive",
        description="Write the assembly as an SSP 1.0 archive: SystemStructure.ssd "
                    "(components, connectors, connections, parameter bindings; step, "
                    "ordering and Gauss-Seidel order as an org.quadfmu annotation) and the "
                    "FMUs under resources/. Run it with 'quadfmu simulate --assembly FILE.ssp'.",
    )
    p.add_argument("--assembly", default=str(PAPER_ASSEMBLY),
                   help="assembly TOML or SSP (default: assemblies/paper.toml)")
    p.add_argument("--out", required=True, help="the .ssp file to write")
    from orchestrator.study.verbs import (
        add_run_arguments,  # the CLI is loaded: it is registering this verb
    )

    add_run_arguments(p, set_help="bind a parameter (repeatable)")
    p.set_defaults(func=cmd_export_ssp)
