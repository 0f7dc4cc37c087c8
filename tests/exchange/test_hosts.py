"""Our FMUs in hosts that are not a Python process, and several of them in one process.

- A plain C host (``hosts/qf_c_host.c``), compiled here with the system C compiler against
  fmpy's FMI 2 headers, that neither links nor preloads libpython: every FMU runs 1 s with
  outputs bit-identical to ``fmpy.simulate_fmu``'s; the plant then PositionPID in one
  process; two different FMUs instantiated from two threads at once, in 20 fresh processes;
  the interpreter chosen by ``QUADFMU_PYTHON`` (a virtual environment's, whatever python3
  PATH holds); every way of having no usable Python ends in a logged message and NULL.
- fmpy in one Python process that never imports quadfmu: every FMU through
  ``fmpy.simulate_fmu`` in turn (each folder removed after its run), in two orders, then all
  eight instantiated at once; and a second build refused while the first is loaded.

The fmpy records are the reference for the C host (fmpy is an independent FMI host: this
checks the loader forwards every call unchanged, not that the laws are right).
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
import venv
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description

pytestmark = pytest.mark.slow

HERE = Path(__file__).resolve().parent
HOST_SOURCE = HERE / "hosts" / "qf_c_host.c"
FMPY_HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"
STEP, T_END = 1e-3, 1.0
NUMPY_FMUS = {"QuadrotorPlant", "PositionASMC", "AttitudeMFISMC"}


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc or gcc) on PATH")
    out = tmp_path_factory.mktemp("c_host") / "qf_c_host"
    subprocess.run([cc, "-O1", "-Wall", "-I", str(FMPY_HEADERS), "-o", str(out),
                    str(HOST_SOURCE), "-ldl", "-lpthread"], check=True, capture_output=True)
    ldd = subprocess.run(["ldd", str(out)], capture_output=True, text=True).stdout
    assert "libpython" not in ldd, ldd
    return out


@pytest.fixture(scope="module")
def unzipped(built_fmus, tmp_path_factory) -> dict[str, Path]:
    """Every FMU extracted once: name -> folder."""
    root = tmp_path_factory.mktemp("unzipped")
    out = {}
    for name, path in built_fmus.items():
        with zipfile.ZipFile(path) as z:
            z.extractall(root / name)
        out[name] = root / name
    return out


def real_outputs(fmu: Path) -> list[tuple[str, int]]:
    md = read_model_description(str(fmu))
    return [(v.name, v.valueReference) for v in md.modelVariables
            if v.causality == "output" and v.type == "Real"]


def job(name: str, folder: Path, fmu: Path, out: Path, t_end: float = T_END) -> str:
    md = read_model_description(str(fmu))
    vrs = ",".join(str(vr) for _, vr in real_outputs(fmu))
    return f"{folder}|{name}|{md.guid}|{t_end}|{STEP}|{out}|{vrs}"


def host_env(**extra) -> dict[str, str]:
    """A host's environment: no Python variables, no preloading; this interpreter's folder
    and the system's on PATH."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("PYTHON", "LD_", "QUADFMU_"))}
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), "/usr/bin", "/bin"])
    env.update(extra)
    return env


def run_host(c_host: Path, *args: str, env=None, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([str(c_host), *args], capture_output=True, text=True, timeout=timeout,
                          env=env if env is not None else host_env(QUADFMU_PYTHON=sys.executable))


def read_host_csv(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", ndmin=2)


# -- fmpy in one Python process, several FMUs in turn -------------------------------------

FMPY_SCRIPT = r"""
import json, sys
import numpy as np
import fmpy
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

fmus, order, out = json.loads(sys.argv[1]), json.loads(sys.argv[2]), sys.argv[3]
assert "fmu_base" not in sys.modules and "orchestrator" not in sys.modules
for k, name in enumerate(order):
    md = read_model_description(fmus[name])
    names = [v.name for v in md.modelVariables
             if v.causality == "output" and v.type == "Real"]
    r = fmpy.simulate_fmu(fmus[name], stop_time=float(sys.argv[4]), step_size=1e-3,
                          output_interval=1e-3, output=names)
    np.save(f"{out}/{k:02d}_{name}.npy", np.column_stack([r[n] for n in ["time", *names]]))
    print("ran", name, flush=True)
# all eight at once in this process
slaves = []
for name in fmus:
    md = read_model_description(fmus[name])
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmus[name]),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    slaves.append(s)
for k in range(10):
    for s in slaves:
        s.doStep(k * 1e-3, 1e-3)
for s in slaves:
    s.terminate()
    s.freeInstance()
print("all at once", len(slaves), flush=True)
"""


#: two fresh processes, each running every FMU in turn and then again; the first pairs are
#: the ones that failed before each FMU's script made its own folder the packages' home
#: (a module of a package loaded from a removed folder): PositionPID then PositionASMC,
#: the plant then AttitudeMFISMC
ORDERS = (("PositionPID", "PositionASMC", "Trajectory", "QuadrotorPlant", "AttitudePID",
           "PositionBS", "AttitudeMFISMC", "PositionSMC"),
          ("QuadrotorPlant", "AttitudeMFISMC", "PositionSMC", "AttitudePID", "PositionBS",
           "Trajectory", "PositionPID", "PositionASMC"))


@pytest.fixture(scope="module")
def fmpy_records(built_fmus, tmp_path_factory) -> dict[str, np.ndarray]:
    """fmpy.simulate_fmu of every FMU in turn, twice, in each order of :data:`ORDERS`, each
    order in one Python process that never imports quadfmu; then all eight at once."""
    fmus = json.dumps({n: str(p) for n, p in built_fmus.items()})

    def one(k):
        out = tmp_path_factory.mktemp(f"fmpy_records{k}")
        order = list(ORDERS[k]) * 2
        proc = subprocess.run([sys.executable, "-c", FMPY_SCRIPT, fmus, json.dumps(order),
                               str(out), str(T_END)],
                              capture_output=True, text=True, timeout=600, cwd=out,
                              env=host_env())
        return order, out, proc

    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(one, range(len(ORDERS))))
    records = {}
    for order, out, proc in runs:
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert proc.stdout.count("ran ") == len(order), proc.stdout
        assert "all at once 8" in proc.stdout, proc.stdout
        for k, name in enumerate(order):
            rec = np.load(out / f"{k:02d}_{name}.npy")
            if name in records:  # every run of an FMU, in either process, gives one record
                np.testing.assert_array_equal(rec, records[name], err_msg=name)
            records[name] = rec
    return records


def test_fmpy_runs_every_fmu_in_turn_in_one_process(fmpy_records, built_fmus):
    assert sorted(fmpy_records) == sorted(built_fmus)
    for name, rec in fmpy_records.items():
        assert rec.shape == (round(T_END / STEP) + 1, 1 + len(real_outputs(built_fmus[name])))
        assert np.isfinite(rec).all(), name


# -- the C host ------------------------------------------------------------------------------


def test_c_host_runs_every_fmu_bit_identical_to_fmpy(c_host, unzipped, built_fmus,
                                                     fmpy_records, tmp_path):
    def one(name):
        out = tmp_path / f"{name}.csv"
        proc = run_host(c_host, job(name, unzipped[name], built_fmus[name], out))
        return name, proc, out

    with ThreadPoolExecutor(2) as pool:
        results = list(pool.map(one, sorted(built_fmus)))
    for name, proc, out in results:
        assert proc.returncode == 0, f"{name}: {proc.stdout}{proc.stderr}"
        got = read_host_csv(out)
        np.testing.assert_array_equal(got, fmpy_records[name], err_msg=name)


def test_c_host_plant_then_pid_in_one_process(c_host, unzipped, built_fmus, fmpy_records,
                                              tmp_path):
    """Each loaded, run and freed in turn: a new instance after every earlier one was freed
    finds the interpreter running (numpy cannot be imported twice), and the host exits 0."""
    order = ("QuadrotorPlant", "PositionPID", "QuadrotorPlant")
    jobs = [job(n, unzipped[n], built_fmus[n], tmp_path / f"{k}_{n}.csv")
            for k, n in enumerate(order)]
    proc = run_host(c_host, *jobs)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "all jobs ran" in proc.stdout
    for k, n in enumerate(order):
        np.testing.assert_array_equal(read_host_csv(tmp_path / f"{k}_{n}.csv"), fmpy_records[n])


def threads_at_once(c_host, unzipped, built_fmus, tmp_path, names, runs):
    """``runs`` fresh host processes, each instantiating ``names`` from one thread each at
    the same moment; the outputs of the processes that failed."""
    def one(k):
        jobs = [job(n, unzipped[n], built_fmus[n], tmp_path / f"{n}_{k}.csv", t_end=0.01)
                for n in names]
        return run_host(c_host, "--threads", *jobs)

    with ThreadPoolExecutor(2) as pool:
        procs = list(pool.map(one, range(runs)))
    return [p.stdout + p.stderr for p in procs if p.returncode != 0]


def test_c_host_two_fmus_instantiated_from_two_threads_at_once(c_host, unzipped, built_fmus,
                                                                tmp_path):
    """Both threads call fmi2Instantiate at the same moment in a process with no Python yet
    (a race to start it), 20 times, each in a fresh process."""
    failed = threads_at_once(c_host, unzipped, built_fmus, tmp_path,
                             ("QuadrotorPlant", "PositionASMC"), 20)
    assert not failed, f"{len(failed)} of 20 failed; first: {failed[0] if failed else ''}"


def test_c_host_all_eight_fmus_from_eight_threads_at_once(c_host, unzipped, built_fmus,
                                                         tmp_path):
    failed = threads_at_once(c_host, unzipped, built_fmus, tmp_path, sorted(built_fmus), 6)
    assert not failed, f"{len(failed)} of 6 failed; first: {failed[0] if failed else ''}"


def test_c_host_uses_the_interpreter_quadfmu_python_names(c_host, unzipped, built_fmus,
                                                          tmp_path):
    """A virtual environment's interpreter, whatever python3 PATH holds: the FMUs run in that
    environment (sys.prefix is the venv), started as its executable."""
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(system_site_packages=True, with_pip=False, symlinks=True).create(env_dir)
    python = env_dir / "bin" / "python"
    jobs = [job(n, unzipped[n], built_fmus[n], tmp_path / f"{n}.csv", t_end=0.01)
            for n in ("PositionPID", "QuadrotorPlant")]
    proc = run_host(c_host, "--print-prefix", *jobs, env=host_env(QUADFMU_PYTHON=str(python)))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"sys.prefix={env_dir}" in proc.stdout, proc.stdout


# -- no usable Python: a message and NULL, never a crash ----------------------------------


def fake_python(folder: Path, **fields) -> Path:
    """An executable that answers the loader's question as a Python with ``fields`` would."""
    lines = {"version": "3.11", "executable": str(folder / "python3"), "shared": "1",
             "library": "", "stdlib": str(Path(os.__file__).parent), "prefix": str(folder),
             "missing": ""}
    lines.update(fields)
    script = folder / "python3"
    folder.mkdir(parents=True, exist_ok=True)
    script.write_text("#!/bin/sh\n" + "".join(f"echo 'quadfmu-probe {k}={v}'\n"
                                              for k, v in lines.items()))
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return script


def refused(c_host, folder, fmu, tmp_path, env) -> str:
    out = tmp_path / "refused.csv"
    proc = run_host(c_host, job(fmu.stem, folder, fmu, out, t_end=0.01), env=env)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 1, f"exit {proc.returncode} (negative: a signal): {text}"
    assert "fmi2Instantiate returned NULL" in text, text
    assert "QUADFMU_PYTHON" in text, text  # every message says how to choose one
    return text


@pytest.mark.parametrize("case", ["none found", "not executable", "stray PYTHONHOME",
                                  "version 3.9", "version 3.15", "no shared library",
                                  "numpy missing"])
def test_no_usable_python_is_a_message_not_a_crash(case, c_host, unzipped, built_fmus,
                                                   tmp_path):
    name = "QuadrotorPlant"
    folder, fmu = unzipped[name], built_fmus[name]
    env = host_env()
    if case == "none found":
        env["PATH"] = str(tmp_path / "empty")
        expect = "found none"
    elif case == "not executable":
        (tmp_path / "python").write_text("not a program")
        env["QUADFMU_PYTHON"] = str(tmp_path / "python")
        expect = "not an executable file"
    elif case == "stray PYTHONHOME":
        env.update(QUADFMU_PYTHON=sys.executable, PYTHONHOME=str(tmp_path / "nowhere"))
        expect = f"PYTHONHOME is set to '{tmp_path / 'nowhere'}'"
    elif case.startswith("version"):
        env["QUADFMU_PYTHON"] = str(fake_python(tmp_path / "fake", version=case.split()[1]))
        expect = f"is Python {case.split()[1]}; quadfmu FMUs need Python 3.10 to 3.14"
    elif case == "no shared library":
        env["QUADFMU_PYTHON"] = str(fake_python(tmp_path / "fake", shared="0"))
        expect = "has no shared libpython (it was built without --enable-shared)"
    else:  # a real virtual environment without numpy, for an FMU that imports it
        env_dir = tmp_path / "bare"
        venv.EnvBuilder(system_site_packages=False, with_pip=False).create(env_dir)
        env["QUADFMU_PYTHON"] = str(env_dir / "bin" / "python")
        expect = "needs the Python module(s) numpy"
    text = refused(c_host, folder, fmu, tmp_path, env)
    assert expect in text, text


def test_an_fmu_without_numpy_runs_where_numpy_is_missing(c_host, unzipped, built_fmus,
                                                          tmp_path):
    """Only the plant, PositionASMC and AttitudeMFISMC list numpy (resources/
    quadfmu_requires.txt); the others run in an interpreter without it."""
    for name, fmu in built_fmus.items():
        with zipfile.ZipFile(fmu) as z:
            listed = z.read("resources/quadfmu_requires.txt").decode().split()
        assert ("numpy" in listed) == (name in NUMPY_FMUS), name
    env_dir = tmp_path / "bare"
    venv.EnvBuilder(system_site_packages=False, with_pip=False).create(env_dir)
    name = "PositionPID"
    proc = run_host(c_host, job(name, unzipped[name], built_fmus[name], tmp_path / "pid.csv",
                                t_end=0.01),
                    env=host_env(QUADFMU_PYTHON=str(env_dir / "bin" / "python")))
    assert proc.returncode == 0, proc.stdout + proc.stderr
