"""The checks and the regeneration of ``quadfmu regress`` (:mod:`orchestrator.study.regress`).

:func:`check_all` runs every FMU of the manifest alone in its own process (the script
:mod:`~orchestrator.study.regress.worker`) and :func:`compare` names the first signal and
time that differ; :func:`update` records new inputs from closed-loop runs and regenerates
the references. Which FMU is fed from which closed-loop run (:data:`CASES`) follows the
FMU catalogue.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write
from orchestrator.fmubuild.catalogue import FMUS, regress_runs
from orchestrator.resources import checkout, data_dir
from orchestrator.study.regress.worker import read_csv, write_csv

#: the checkout's top (an installed copy: the folder holding ``orchestrator/``)
REPO = checkout() or Path(__file__).resolve().parents[3]
#: the references: ``tests/data/regress/`` of a checkout, or the wheel's copy
DATA = data_dir("regress")
MANIFEST = "manifest.json"
#: the worker script each check starts (``python -I``)
WORKER_SCRIPT = Path(__file__).resolve().with_name("worker.py")
H = 1e-3
T_END = 2.0
STRIDE = 5  # CSV rows every STRIDE*H
RTOL, ATOL = 1e-9, 1e-12

#: closed-loop runs that record the inputs: name -> (position, attitude) controller keys
RUNS = regress_runs()  # the catalogue's (paper, pid, bs, smc)
#: parameters of every closed-loop run (and of the plant's run alone)
RUN_PARAMS = {"plant.noise_std": 1e-3, "plant.noise_std_rate": 2e-3, "plant.seed": 11}


def cases_of(runs: dict = RUNS) -> dict[str, tuple[str, str]]:
    """FMU -> (run, component) whose inputs it is fed: each FMU of the catalogue from the
    first run that flies it (the plant and the trajectory from the first run).

    The component is the FMU's role (the paper assembly names its components by role);
    the order is by run, then catalogue order.
    """
    cases: dict[str, tuple[str, str]] = {}
    for run, (position, attitude) in runs.items():
        chosen = {"position": position, "attitude": attitude}
        for spec in FMUS:
            flown = spec.role in ("plant", "trajectory") or chosen.get(spec.role) == spec.key
            if flown and spec.name not in cases:
                cases[spec.name] = (run, spec.role)
    return cases


#: FMU -> (run, component) whose inputs it is fed
CASES = cases_of()


def run_alone(job: dict, workdir: Path, python: str | None = None, timeout: float = 600) -> dict:
    """Run the worker (:func:`~orchestrator.study.regress.worker.simulate_alone`) in a
    fresh process (``python -I``) and return its result.

    Raises
    ------
    RuntimeError
        With the worker's output, when it fails.
    """
    import subprocess

    workdir.mkdir(parents=True, exist_ok=True)
    job_path, out_path = workdir / "job.json", workdir / "out.npz"
    atomic_write(job_path, json.dumps(job))
    proc = subprocess.run([python or sys.executable, "-I", str(WORKER_SCRIPT),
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
    if workdir is None:  # the workers' files live as long as the check
        with tempfile.TemporaryDirectory(prefix="quadfmu-regress-") as tmp:
            return check_all(fmus, data_dir, Path(tmp), workers, python, names)
    base = Path(workdir)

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


# -- regenerating (quadfmu regress --update) ---------------------------------------------


def record_inputs(fmu_dir: Path, paper: Path, stop=None
                  ) -> dict[str, tuple[list[str], np.ndarray]]:
    """Closed-loop runs (:data:`RUNS`): FMU name -> (input names, rows at every k*h);
    ``stop`` (the caller's stop object) is read by each run.

    Under the paper's Gauss-Seidel order (position, attitude, plant, trajectory) every
    component reads at step k exactly the values in record row k of its sources' columns
    (docs/timing.md, Gauss-Seidel ordering), so row k of the table is what the FMU was
    given before doStep(t_k).
    """
    from orchestrator.cosim import master
    from orchestrator.cosim.system.checks import check_assembly
    from orchestrator.cosim.system.toml_reader import read_toml as load_assembly
    from orchestrator.study.common import swap_roles

    out = {}
    for run, (position, attitude) in RUNS.items():
        assembly = swap_roles(load_assembly(paper, fmu_dir=fmu_dir, check=False), position,
                              attitude).with_parameters(RUN_PARAMS)
        assembly = assembly.with_experiment(t_end=T_END, step=H)
        checked = check_assembly(assembly)
        if checked.ordering != "gauss-seidel":
            raise RuntimeError(f"{paper}: the input recording needs Gauss-Seidel")
        rec = master.run(assembly, stop=stop)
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
           workers: int = 2, log=print, stop=None) -> dict:
    """Regenerate inputs, references and the manifest (see the module docstring).

    Returns
    -------
    dict
        The new manifest.
    """
    import tempfile
    from concurrent.futures import ThreadPoolExecutor

    import fmpy

    from orchestrator.cosim.description.model import fmu_info
    from orchestrator.study.common import PAPER_ASSEMBLY

    data_dir = Path(data_dir)
    data_dir.mkdir(parents=True, exist_ok=True)
    fmu_dir = Path(fmu_dir)
    tables = record_inputs(fmu_dir, Path(paper or PAPER_ASSEMBLY), stop)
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
    with tempfile.TemporaryDirectory(prefix="quadfmu-regress-") as tmp:  # workers' files

        def one(name: str):
            res = run_alone(job_for(name, fmu_dir / f"{name}.fmu", manifest, data_dir),
                            Path(tmp) / name)
            rows = np.rint(np.arange(0, n + 1, STRIDE)).astype(int)
            write_csv(data_dir / f"{name}_ref.csv", manifest["fmus"][name]["outputs"],
                      np.column_stack([res["time"][rows], res["y"][rows]]))
            return name

        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            for name in pool.map(one, list(CASES)):
                log(f"regress: wrote {name}_in.csv, {name}_ref.csv")
    atomic_write(data_dir / MANIFEST, json.dumps(manifest, indent=1) + "\n")
    return manifest
