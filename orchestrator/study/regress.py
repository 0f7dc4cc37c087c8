"""``quadfmu regress``: every FMU alone against recorded inputs and reference outputs.

For each of the eight FMUs, ``tests/data/regress/`` holds ``<FMU>_in.csv`` (the FMU's
inputs, recorded from a short closed-loop run, so they are realistic) and ``<FMU>_ref.csv``
(its outputs when run alone on those inputs), with ``manifest.json`` (step, duration,
parameters, columns, tolerances). A check runs each FMU through ``fmpy.simulate_fmu``, as a
user of another tool would, each in its own process (fmpy deletes its extraction folder
after ``simulate_fmu``, and a second FMU in the same process would find the shared bundled
package gone), and reports the first signal and time that differ.

``quadfmu regress --update`` regenerates everything: four closed-loop runs of 2 s at 1 ms
(Gauss-Seidel, the paper's diagram with each controller; plant measurement noise on, seed
fixed) give the inputs, written every 5 ms; then every FMU is run alone by fmpy on the
inputs read back from the CSV, and its outputs at the CSV's times become the reference.

How fmpy 0.3 feeds a co-simulation FMU (``fmpy.simulation.simulateCS`` and ``Input``),
which makes the references reproducible:

* it steps at ``output_interval`` (always given: otherwise it picks its own step, SPEC
  §10), computing communication points as ``start + n*h`` (no accumulation), and records
  the outputs after initialisation and after every step (row n: values after step n-1);
* before each ``doStep(t_n, h)`` (and once in initialisation mode, at t0) it sets every
  continuous Real input to the linear interpolation of the input table at t_n: exactly the
  table's value where t_n is one of its times (the CSV's times are written as ``k*h`` with
  17 significant digits, so they match fmpy's t_n bit for bit), linear in between, the
  first value before the table and the last after it;
* repeated time stamps would be input events (the step would be cut there), and
  parameters given as ``start_values`` are set before initialisation. The CSVs have no
  repeated times.

Run as a script (``python regress.py JOB.json OUT.npz``), this file imports only numpy and
fmpy: that is the worker each check starts, and it never imports a quadfmu package.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "tests" / "data" / "regress"
MANIFEST = "manifest.json"
H = 1e-3
T_END = 2.0
STRIDE = 5  # CSV rows every STRIDE*H
RTOL, ATOL = 1e-9, 1e-12

#: closed-loop runs that record the inputs: name -> (position, attitude) controller keys
RUNS = {"paper": ("asmc", "mfismc"), "pid": ("pid", "pid"), "bs": ("bs", "mfismc"),
        "smc": ("smc", "mfismc")}
#: parameters of every closed-loop run (and of the plant's run alone)
RUN_PARAMS = {"plant.noise_std": 1e-3, "plant.noise_std_rate": 2e-3, "plant.seed": 11}
#: FMU -> (run, component) whose inputs it is fed
CASES = {
    "QuadrotorPlant": ("paper", "plant"),
    "Trajectory": ("paper", "trajectory"),
    "PositionASMC": ("paper", "position"),
    "AttitudeMFISMC": ("paper", "attitude"),
    "PositionPID": ("pid", "position"),
    "AttitudePID": ("pid", "attitude"),
    "PositionBS": ("bs", "position"),
    "PositionSMC": ("smc", "position"),
}
BUNDLED = ("fmu_base", "plant_fmu", "controller_fmu", "orchestrator")


# ---------------------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------------------


def write_csv(path: Path, names: list[str], rows: np.ndarray) -> None:
    """``time,<names>`` then one row per line, 17 significant digits (exact round trip)."""
    with path.open("w", newline="\n") as handle:
        handle.write(",".join(["time", *names]) + "\n")
        for row in rows:
            handle.write(",".join(f"{v:.17g}" for v in row) + "\n")


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """Column names (after ``time``) and the table (time in column 0)."""
    with path.open() as handle:
        header = handle.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if header[0] != "time" or data.shape[1] != len(header):
        raise ValueError(f"{path}: expected a 'time' column then {len(header) - 1} columns")
    return header[1:], data


# ---------------------------------------------------------------------------------------
# The worker: one FMU through fmpy.simulate_fmu (numpy and fmpy only)
# ---------------------------------------------------------------------------------------


def simulate_alone(job: dict) -> dict:
    """Run one FMU alone through ``fmpy.simulate_fmu`` (see the module docstring).

    The FMU is extracted with ``fmpy.extract`` and instantiated with
    ``fmpy.instantiate_fmu`` so that the instance is terminated and freed on every path
    (``simulate_fmu`` frees only after a successful run), and the pythonfmu state is
    released before the process exits (:func:`_release_at_exit`).

    Parameters
    ----------
    job : dict
        ``fmu``, ``h``, ``t_end``, ``params``, ``outputs``, and ``inputs_csv``.

    Returns
    -------
    dict
        ``time`` and ``y`` (rows: after initialisation, then after every step; columns in
        ``outputs`` order) and ``origins`` (where each quadfmu package was imported from).
    """
    import atexit

    import fmpy

    names, table = read_csv(Path(job["inputs_csv"]))
    signals = np.empty(len(table), dtype=[("time", np.float64)]
                       + [(n, np.float64) for n in names])
    for i, name in enumerate(["time", *names]):
        signals[name] = table[:, i]
    md = fmpy.read_model_description(job["fmu"])
    unzipdir = fmpy.extract(job["fmu"])
    library = (Path(unzipdir) / "binaries" / fmpy.platform
               / (md.coSimulation.modelIdentifier + fmpy.sharedLibraryExtension))
    atexit.register(_release_at_exit, str(library), unzipdir)
    instance = fmpy.instantiate_fmu(unzipdir, md, fmi_type="CoSimulation")
    try:
        result = fmpy.simulate_fmu(
            unzipdir, fmi_type="CoSimulation", start_time=0.0,
            stop_time=float(job["t_end"]), output_interval=float(job["h"]),
            start_values=dict(job.get("params", {})), input=signals,
            output=list(job["outputs"]), validate=True, model_description=md,
            fmu_instance=instance, terminate=False,
        )
    finally:
        try:
            instance.terminate()
        finally:
            instance.freeInstance()
    y = np.column_stack([result[n] for n in job["outputs"]])
    origins = {m: getattr(sys.modules.get(m), "__file__", None) for m in BUNDLED}
    return {"time": np.asarray(result["time"]), "y": y, "origins": origins}


def _release_at_exit(library: str, unzipdir: str) -> None:
    """Release pythonfmu 0.7.0's interpreter state before the library's own destructor.

    The first pythonfmu library loaded stays loaded until exit, and pythonfmu's exit-time
    destructor then touches freed memory (aborts seen as "corrupted double-linked list";
    ``orchestrator/cosim/fmu.py`` explains it): calling its exported ``finalizePythonInterpreter``
    from an atexit handler first avoids that. Then the extraction folder is removed.
    """
    import ctypes
    import os
    import shutil

    try:
        lib = ctypes.CDLL(library, mode=os.RTLD_NOLOAD | os.RTLD_NOW)  # only if still loaded
        finalize = lib.finalizePythonInterpreter
        finalize.argtypes, finalize.restype = [], None
        finalize()
    except (OSError, AttributeError):
        pass
    shutil.rmtree(unzipdir, ignore_errors=True)


def _worker(job_path: str, out_path: str) -> int:
    job = json.loads(Path(job_path).read_text())
    res = simulate_alone(job)
    np.savez(out_path, time=res["time"], y=res["y"], origins=json.dumps(res["origins"]))
    return 0


# ---------------------------------------------------------------------------------------
# Driving the workers (the CLI and the tests)
# ---------------------------------------------------------------------------------------


def run_alone(job: dict, workdir: Path, python: str | None = None, timeout: float = 600) -> dict:
    """Run :func:`simulate_alone` in a fresh process (``python -I``) and return its result.

    Raises
    ------
    RuntimeError
        With the worker's output, when it fails.
    """
    import subprocess

    workdir.mkdir(parents=True, exist_ok=True)
    job_path, out_path = workdir / "job.json", workdir / "out.npz"
    job_path.write_text(json.dumps(job))
    proc = subprocess.run([python or sys.executable, "-I", str(Path(__file__).resolve()),
                           str(job_path), str(out_path)], capture_output=True, text=True,
                          cwd=workdir, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"{Path(job['fmu']).name}: fmpy worker failed ({proc.returncode})"
                           f":\n{proc.stdout}\n{proc.stderr}")
    with np.load(out_path) as z:
        return {"time": z["time"], "y": z["y"], "origins": json.loads(str(z["origins"])),
                "log": proc.stdout + proc.stderr}


def load_manifest(data_dir: Path = DATA) -> dict:
    """The manifest of the references (``manifest.json``)."""
    return json.loads((Path(data_dir) / MANIFEST).read_text())


def job_for(name: str, fmu: Path, manifest: dict, data_dir: Path = DATA) -> dict:
    """The worker job that reproduces FMU ``name``'s reference."""
    case = manifest["fmus"][name]
    inputs = Path(data_dir) / f"{name}_in.csv"  # Trajectory's has no input column
    return {"fmu": str(fmu), "h": manifest["h"], "t_end": manifest["t_end"],
            "params": case["params"], "outputs": case["outputs"],
            "inputs_csv": str(inputs)}


def compare(name: str, result: dict, manifest: dict, data_dir: Path = DATA) -> str | None:
    """None if FMU ``name``'s run matches its reference, else a message naming the first
    time and the signals that differ."""
    case = manifest["fmus"][name]
    outputs, ref = read_csv(Path(data_dir) / f"{name}_ref.csv")
    if outputs != case["outputs"]:
        return f"{name}: reference columns {outputs} != manifest outputs {case['outputs']}"
    rows = np.rint(ref[:, 0] / manifest["h"]).astype(int)
    if rows.max() >= len(result["y"]):
        return (f"{name}: the run has {len(result['y'])} rows, the reference goes to row "
                f"{rows.max()}")
    got = result["y"][rows]
    if not np.array_equal(result["time"][rows], ref[:, 0]):
        return f"{name}: the run's times differ from the reference's"
    rtol, atol = case["rtol"], case["atol"]
    bad = ~(np.abs(got - ref[:, 1:]) <= atol + rtol * np.abs(ref[:, 1:]))
    if not bad.any():
        return None
    first_row = int(np.flatnonzero(bad.any(axis=1))[0])
    cols = np.flatnonzero(bad[first_row])
    t = ref[first_row, 0]
    c = int(cols[0])
    others = [outputs[int(i)] for i in cols[1:]]
    later = sorted({outputs[int(i)] for i in np.flatnonzero(bad.any(axis=0))} - {outputs[c]}
                   - set(others))
    msg = (f"{name}: output {outputs[c]!r} first differs at t = {t:.3f} s (row {rows[first_row]}"
           f"): got {got[first_row, c]!r}, reference {ref[first_row, c + 1]!r} "
           f"(|diff| {abs(got[first_row, c] - ref[first_row, c + 1]):.3g} > "
           f"{atol:g} + {rtol:g}*|ref|)")
    if others:
        msg += f"; at the same time also {', '.join(others)}"
    if later:
        msg += f"; later also {', '.join(later)}"
    return msg


def check_all(fmus: dict[str, Path], data_dir: Path = DATA, workdir: Path | None = None,
              workers: int = 2, python: str | None = None,
              names: list[str] | None = None) -> dict[str, str | None]:
    """Run every FMU of the manifest alone (``workers`` processes at a time) and compare.

    Parameters
    ----------
    fmus : dict
        FMU name -> ``.fmu`` path.
    data_dir, workdir : Path
        The references; a folder for the workers' files (default: a new temp folder).
    workers : int
    python : str, optional
        The interpreter of the workers (default: this one).
    names : list of str, optional
        Check only these FMUs (default: every FMU of the manifest).

    Returns
    -------
    dict
        FMU name -> None (matches) or the message of :func:`compare` (or of the failure).
    """
    import tempfile
    from concurrent.futures import ThreadPoolExecutor

    manifest = load_manifest(data_dir)
    base = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="quadfmu-regress-"))

    def one(name: str) -> str | None:
        if name not in fmus:
            return f"{name}: no FMU to check"
        try:
            res = run_alone(job_for(name, fmus[name], manifest, data_dir), base / name, python)
        except RuntimeError as exc:
            return str(exc)
        foreign = {p: f for p, f in res["origins"].items()
                   if f and "resources" not in Path(f).parts}
        if foreign:
            return f"{name}: bundled packages imported from outside the FMU: {foreign}"
        return compare(name, res, manifest, data_dir)

    unknown = sorted(set(names or ()) - set(manifest["fmus"]))
    if unknown:
        raise ValueError(f"no reference for {', '.join(unknown)}; known: "
                         f"{', '.join(manifest['fmus'])}")
    names = [n for n in manifest["fmus"] if names is None or n in names]
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        return dict(zip(names, pool.map(one, names), strict=True))


# ---------------------------------------------------------------------------------------
# Regenerating (quadfmu regress --update)
# ---------------------------------------------------------------------------------------


def record_inputs(fmu_dir: Path, paper: Path) -> dict[str, tuple[list[str], np.ndarray]]:
    """Closed-loop runs (:data:`RUNS`): FMU name -> (input names, rows at every k*h).

    Under the paper's Gauss-Seidel order (position, attitude, plant, trajectory) every
    component reads at step k exactly the values in record row k of its sources' columns
    (SPEC §7), so row k of the table is what the FMU was given before doStep(t_k).
    """
    from orchestrator.cosim import master
    from orchestrator.cosim.assembly import check_assembly, load_assembly
    from orchestrator.study.common import swap_roles

    out = {}
    for run, (position, attitude) in RUNS.items():
        assembly = swap_roles(load_assembly(paper, fmu_dir=fmu_dir, check=False), position,
                              attitude).with_parameters(RUN_PARAMS)
        assembly = assembly.with_experiment(t_end=T_END, step=H)
        checked = check_assembly(assembly)
        if checked.ordering != "gauss-seidel":
            raise RuntimeError(f"{paper}: the input recording needs Gauss-Seidel")
        rec = master.run(assembly)
        n = checked.n_steps
        for name, (case_run, comp) in CASES.items():
            if case_run != run:
                continue
            fmu = Path(checked.infos[comp].path).stem
            if fmu != name:
                raise RuntimeError(f"run {run!r}: component {comp!r} is {fmu}, not {name}")
            sources = checked.sources[comp]
            names = [i for i, _, _ in sources]
            table = np.column_stack([np.arange(n) * H]
                                    + [rec[f"{s}.{o}"][:n] for _, s, o in sources])
            out[name] = (names, table)
    return out


def update(fmu_dir: Path, data_dir: Path = DATA, paper: Path | None = None,
           workers: int = 2, log=print) -> dict:
    """Regenerate inputs, references and the manifest (see the module docstring).

    Returns
    -------
    dict
        The new manifest.
    """
    import tempfile
    from concurrent.futures import ThreadPoolExecutor

    import fmpy

    from orchestrator.cosim.fmu import fmu_info
    from orchestrator.study.common import PAPER_ASSEMBLY

    data_dir = Path(data_dir)
    data_dir.mkdir(parents=True, exist_ok=True)
    fmu_dir = Path(fmu_dir)
    tables = record_inputs(fmu_dir, Path(paper or PAPER_ASSEMBLY))
    n = round(T_END / H)
    keep = sorted(set(range(0, n, STRIDE)) | {n - 1})
    manifest = {
        "generated_by": "quadfmu regress --update",
        "fmpy": fmpy.__version__,
        "h": H, "t_end": T_END, "stride": STRIDE,
        "closed_loop": {"runs": {k: list(v) for k, v in RUNS.items()}, "params": RUN_PARAMS,
                        "ordering": "gauss-seidel"},
        "fmus": {},
    }
    for name in CASES:
        info = fmu_info(fmu_dir / f"{name}.fmu")
        outputs = [o for o in info.outputs if info.variables[o].type == "Real"]
        names, table = tables[name]
        write_csv(data_dir / f"{name}_in.csv", names, table[keep])  # Trajectory: time only
        comp = CASES[name][1]
        params = {k.partition(".")[2]: v for k, v in RUN_PARAMS.items()
                  if k.startswith(comp + ".")}
        manifest["fmus"][name] = {"run": CASES[name][0], "component": comp, "params": params,
                                  "inputs": names, "outputs": outputs, "rtol": RTOL,
                                  "atol": ATOL}
    base = Path(tempfile.mkdtemp(prefix="quadfmu-regress-"))

    def one(name: str):
        res = run_alone(job_for(name, fmu_dir / f"{name}.fmu", manifest, data_dir), base / name)
        rows = np.rint(np.arange(0, n + 1, STRIDE)).astype(int)
        write_csv(data_dir / f"{name}_ref.csv", manifest["fmus"][name]["outputs"],
                  np.column_stack([res["time"][rows], res["y"][rows]]))
        return name

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        for name in pool.map(one, list(CASES)):
            log(f"regress: wrote {name}_in.csv, {name}_ref.csv")
    (data_dir / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest


# ---------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------


def cmd_regress(args) -> int:
    """Check (default) or regenerate (``--update``) the per-FMU references."""
    from orchestrator.study.common import FMU_DIR

    fmu_dir = Path(args.fmu_dir) if args.fmu_dir else FMU_DIR
    data_dir = Path(args.data) if args.data else DATA
    if args.update:
        manifest = update(fmu_dir, data_dir, workers=args.workers)
        size = sum(f.stat().st_size for f in data_dir.glob("*.csv"))
        print(f"regress: {len(manifest['fmus'])} references in {data_dir} "
              f"({size / 1e6:.2f} MB)")
        return 0
    fmus = {p.stem: p for p in fmu_dir.glob("*.fmu")}
    try:
        results = check_all(fmus, data_dir, workers=args.workers, names=args.only or None)
    except (ValueError, OSError) as exc:
        print(f"quadfmu: error: {exc}", file=sys.stderr)
        return 2
    for name, msg in results.items():
        print(f"{name:16s} {'ok' if msg is None else 'DIFFERS'}")
    bad = [m for m in results.values() if m]
    for msg in bad:
        print(msg, file=sys.stderr)
    return 1 if bad else 0


def register(subparsers) -> None:
    """Add the ``regress`` verb."""
    p = subparsers.add_parser(
        "regress", help="run every FMU alone (fmpy) against its recorded reference",
        description="Run each FMU alone through fmpy.simulate_fmu on recorded inputs and "
                    "compare with its reference outputs (tests/data/regress/); --update "
                    "records new inputs from closed-loop runs and regenerates the references.",
    )
    p.add_argument("--update", action="store_true", help="regenerate inputs and references")
    p.add_argument("--fmu-dir", default=None, help="FMU folder (default: fmus/)")
    p.add_argument("--data", default=None, help="reference folder (default: tests/data/regress)")
    p.add_argument("--only", nargs="*", help="check only these FMUs (by name)")
    p.add_argument("--workers", type=int, default=2, help="FMU processes at a time (default 2)")
    p.set_defaults(func=cmd_regress)


if __name__ == "__main__":
    sys.exit(_worker(sys.argv[1], sys.argv[2]))
