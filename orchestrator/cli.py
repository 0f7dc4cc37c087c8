"""``quadfmu``: one verb per job, each a thin call into the library."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from orchestrator.study import VERBS
from orchestrator.study.common import FMU_DIR, PAPER_ASSEMBLY, REPO
from orchestrator.study.verbs import (
    add_run_arguments,
    apply_swaps,
    new_out_dir,
    parse_sets,
    usage_error,
)

DEFAULT_ASSEMBLY = PAPER_ASSEMBLY


# -- build ------------------------------------------------------------------
def cmd_build(args) -> int:
    from orchestrator.fmubuild import build

    out = Path(args.out)
    paths = build.build_all(out, names=args.only or None,
                            progress=lambda p: print(f"built {p}"))
    bad = 0
    for p in paths:
        msgs = build.validate(p)
        if msgs:
            bad += 1
            print(f"{p.name}: fmpy validation: {'; '.join(msgs)}", file=sys.stderr)
    print(f"{len(paths)} FMUs in {out} ({'all validate clean' if not bad else f'{bad} invalid'})")
    return 1 if bad else 0


# -- info -------------------------------------------------------------------
def cmd_info(args) -> int:
    from orchestrator.cosim.info import describe

    path = Path(args.fmu)
    if not path.exists() and (FMU_DIR / path).exists():
        path = FMU_DIR / path
    if not path.exists() and (FMU_DIR / f"{args.fmu}.fmu").exists():
        path = FMU_DIR / f"{args.fmu}.fmu"
    if not path.exists():
        return usage_error(f"no FMU at {args.fmu} (nor in {FMU_DIR})")
    print(describe(path))
    return 0


# -- simulate ---------------------------------------------------------------
def cmd_simulate(args) -> int:
    from orchestrator.cosim import assembly as asm
    from orchestrator.cosim import master, record
    from orchestrator.cosim.load import load_assembly
    from orchestrator.study import report

    try:
        a = load_assembly(args.assembly)
        a = apply_swaps(a, args.position, args.attitude)
        params = parse_sets(args.set)
    except (ValueError, OSError, asm.AssemblyError) as e:
        return usage_error(str(e))
    out = Path(args.out) if args.out else new_out_dir(REPO / "results", "simulate")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    failed = None
    try:
        rec = master.run(a, params=params, t_end=args.t_end, dt=args.dt,
                         ordering=args.ordering, fmu_dir=args.fmu_dir, progress=True)
    except master.SimulationError as e:
        failed = e
        rec = e.result
    except asm.AssemblyError as e:
        return usage_error(str(e))
    wall = time.perf_counter() - t0
    record.write_csv(rec, out / "result.csv")
    info = {"assembly": str(args.assembly), "wall_time_s": wall, "ordering": args.ordering,
            "failed": str(failed) if failed else None}
    report.simulate_report(rec, out, info)
    print(f"wrote {out}/result.csv, metrics.json, report.md ({len(rec)} rows, {wall:.1f} s)")
    if failed:
        print(f"quadfmu: simulation failed: {failed}", file=sys.stderr)
        return 1
    m = json.loads((out / "metrics.json").read_text())
    if "rms_ex" in m:
        print(f"RMS e_x {m['rms_ex']:.5f}  e_y {m['rms_ey']:.5f}  e_z {m['rms_ez']:.5f} m")
    return 0


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="quadfmu",
        description="FMI co-simulation of An, Zhou & Wang (2024): build, simulate, reproduce.",
    )
    sub = p.add_subparsers(dest="verb", required=True)

    b = sub.add_parser("build", help="build every FMU into fmus/ (or --out)")
    b.add_argument("--out", default=str(FMU_DIR), help="output folder (default: fmus/)")
    b.add_argument("--only", nargs="*", help="build only these FMUs (by name)")
    b.set_defaults(func=cmd_build)

    i = sub.add_parser("info", help="ports, units, parameters and defaults of an FMU")
    i.add_argument("fmu", help="path to an .fmu, or a name in fmus/")
    i.set_defaults(func=cmd_info)

    s = sub.add_parser("simulate", help="run an assembly; write result.csv, metrics.json, report")
    s.add_argument("--assembly", default=str(DEFAULT_ASSEMBLY), help="assembly TOML (or .ssp)")
    add_run_arguments(s, set_help="override a parameter (repeatable)")
    s.add_argument("--out", default=None, help="output folder (default: new folder in results/)")
    s.set_defaults(func=cmd_simulate)

    import importlib
    import importlib.util

    for verb in VERBS:
        mod = f"{__package__}.study.{verb}"
        if importlib.util.find_spec(mod) is not None:
            importlib.import_module(mod).register(sub)
    from orchestrator.study.sweep.verb import register as register_sweep

    register_sweep(sub)
    return p


def main(argv=None) -> int:
    args = make_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
