"""The worker of ``quadfmu regress``: one FMU alone through ``fmpy.simulate_fmu``.

Also the CSV format of the inputs and references (``time`` then one column per signal,
17 significant digits). Run as a script (``python -I worker.py JOB.json OUT.npz``), this
file imports only numpy and fmpy and never a quadfmu package: the bundled packages an FMU
imports must come from the FMU itself (:mod:`orchestrator.study.regress` explains how
fmpy feeds the inputs).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

#: the packages whose origin a run reports (each must come from the FMU's resources)
BUNDLED = ("fmu_base", "plant_fmu", "controller_fmu", "orchestrator")


# ---------------------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------------------


def _replace_with(path: Path, write, mode: str = "w") -> None:
    """Write a temporary file beside ``path`` and move it over ``path``: a link there is
    replaced, never written through (this script imports no quadfmu module, so it does
    what ``orchestrator.cosim.files.atomic_write_with`` does with the standard library)."""
    import os
    import tempfile

    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **({"newline": "\n"} if "b" not in mode else {})) as handle:
            write(handle)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_csv(path: Path, names: list[str], rows: np.ndarray) -> None:
    """``time,<names>`` then one row per line, 17 significant digits (exact round trip)."""
    def write(handle) -> None:
        handle.write(",".join(["time", *names]) + "\n")
        for row in rows:
            handle.write(",".join(f"{v:.17g}" for v in row) + "\n")

    _replace_with(Path(path), write)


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
    ``orchestrator/cosim/description/pythonfmu.py`` explains it): calling its exported
    ``finalizePythonInterpreter`` from an atexit handler first avoids that. Then the
    extraction folder is removed.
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
    _replace_with(Path(out_path), lambda h: np.savez(h, time=res["time"], y=res["y"],
                                                     origins=json.dumps(res["origins"])), "wb")
    return 0


if __name__ == "__main__":
    sys.exit(_worker(sys.argv[1], sys.argv[2]))
