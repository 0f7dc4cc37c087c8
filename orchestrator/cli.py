"""``quadfmu``: one verb per job, each a thin call into the library."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from orchestrator.study import VERBS
from orchestrator.study.common import ATTITUDE_FMUS, FMU_DIR, PAPER_ASSEMBLY, POSITION_FMUS, REPO

DEFAULT_ASSEMBLY = PAPER_ASSEMBLY


def new_out_dir(base: Path, stem: str) -> Path:
    """A fresh folder ``base/stem-YYYYmmdd-HHMMSS[-n]``."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    d = base / f"{stem}-{stamp}"
    n = 1
    while d.exists():
        n += 1
        d = base / f"{stem}-{stamp}-{n}"
    return d


def _err(msg: str) -> int:
    print(f"quadfmu: error: {msg}", file=sys.stderr)
    return 2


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
        return _err(f"no FMU at {args.fmu} (nor in {FMU_DIR})")
    print(describe(path))
    return 0


# -- simulate ---------------------------------------------------------------
def apply_swaps(assembly, position=None, attitude=None):
    """Swap the FMU of the ``position``/``attitude`` role (a flag overrides the file)."""
    from orchestrator.study.common import swap_roles

    return swap_roles(assembly, position, attitude, warn=lambda m: print(m, file=sys.stderr))


def parse_sets(items) -> dict:
    """``comp.var=value`` pairs into a dict (numbers parsed)."""
    out = {}
    for it in items or ():
        if "=" not in it:
            raise ValueError(f"--set {it!r}: expected component.variable=value")
        k, v = it.split("=", 1)
        try:
            val = int(v)
        except ValueError:
            val = float(v)
        out[k.strip()] = val
    return out


def cmd_simulate(args) -> int:
    from orchestrator.cosim import assembly as asm
    from orchestrator.cosim import master, record
    from orchestrator.study import report

    try:
        a = asm.load_assembly(args.assembly)
        a = apply_swaps(a, args.position, args.attitude)
        params = parse_sets(args.set)
    except (ValueError, OSError, asm.AssemblyError) as e:
        return _err(str(e))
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
        return _err(str(e))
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


def add_run_arguments(p, set_help: str) -> None:
    """The options every verb that runs or writes an assembly shares."""
    p.add_argument("--t-end", type=float, default=None, help="end time, s (default: assembly)")
    p.add_argument("--dt", type=float, default=None, help="communication step, s")
    p.add_argument("--ordering", choices=["gauss-seidel", "jacobi"], default=None)
    p.add_argument("--position", choices=sorted(POSITION_FMUS), default=None,
                   help="swap the position controller")
    p.add_argument("--attitude", choices=sorted(ATTITUDE_FMUS), default=None,
                   help="swap the attitude controller")
    p.add_argument("--set", action="append", metavar="COMP.VAR=VALUE", help=set_help)
    p.add_argument("--fmu-dir", default=None, help="where to find the FMUs (default: assembly's)")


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
