"""quadfmu installed from its wheel, as a user installs it: every verb from an empty folder.

Once per session: the sdist and the wheel are built (``python -m build``: the wheel is
built from the sdist) from a copy of the checkout (its tracked and untracked, not ignored
files: a build leaves ``build/`` and ``*.egg-info`` behind, which must not land in the
work tree other test processes read), and a second wheel straight from that copy; both
wheels must hold the same files. The wheel is installed into a fresh virtual environment
outside the repository, its dependencies from the package index (pip's cache helps), and
``orchestrator`` must be imported from that environment. Then, from an empty folder, each
verb runs briefly (with its shortening options) on the packaged FMUs, assemblies, studies
and references, the verbs that would rewrite the source tree refuse (exit 2, saying why),
nothing is written into the installation, and the Python API flies the packaged paper
assembly by name.

Skipped, with pip's last line, only when pip cannot reach the package index (under
``CI=true`` that skip is a failure: tests/conftest.py).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import venv
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from orchestrator.fmubuild.catalogue import FMUS
from tests.exchange.test_fresh_env import NETWORK_ERRORS

pytestmark = pytest.mark.slow  # builds a wheel and a venv with pip

REPO = Path(__file__).resolve().parents[2]
#: the layout of the packaged data in the wheel (orchestrator.resources.LAYOUT)
DATA = "orchestrator/_data"


def _env(extra_path: Path | None = None) -> dict:
    """This environment without Python's own variables (no PYTHONPATH into the checkout)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env.pop("QUADFMU_CACHE", None)  # the exchange tests' SSP cache (conftest) is ours
    if extra_path is not None:
        env["PATH"] = f"{extra_path}{os.pathsep}{env.get('PATH', '')}"
    return env


def _network_or_fail(proc: subprocess.CompletedProcess, what: str) -> None:
    if proc.returncode == 0:
        return
    log = proc.stdout + proc.stderr
    if any(e in log for e in NETWORK_ERRORS):
        pytest.skip(f"pip cannot reach the package index: {log.strip().splitlines()[-1]}")
    pytest.fail(f"{what} failed ({proc.returncode}):\n{log[-6000:]}")


def _copy_checkout(dest: Path) -> Path:
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=REPO,
                           capture_output=True, check=True).stdout.decode().split("\0")
    for rel in filter(None, files):
        src = REPO / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    return dest


def _build(src: Path, outdir: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "build", "--outdir", str(outdir), *args,
                           str(src)], capture_output=True, text=True, timeout=900,
                          env=_env())


@pytest.fixture(scope="session")
def dists(tmp_path_factory) -> dict:
    """The sdist, its wheel, and a wheel built straight from the checkout's copy."""
    root = tmp_path_factory.mktemp("wheel-build")
    src = _copy_checkout(root / "src")
    t0 = time.perf_counter()
    _network_or_fail(_build(src, root / "from-sdist"), "python -m build (sdist, then wheel)")
    wall = time.perf_counter() - t0
    _network_or_fail(_build(src, root / "direct", "--wheel"), "python -m build --wheel")
    found = {"sdist": next((root / "from-sdist").glob("*.tar.gz")),
             "wheel": next((root / "from-sdist").glob("*.whl")),
             "direct": next((root / "direct").glob("*.whl")), "build_s": wall}
    print(f"\nwheel {found['wheel'].name}: {found['wheel'].stat().st_size / 1e6:.2f} MB, "
          f"sdist {found['sdist'].stat().st_size / 1e6:.2f} MB, built in {wall:.0f} s")
    return found


@pytest.fixture(scope="session")
def installed(dists, tmp_path_factory) -> dict:
    """A fresh venv outside the repository holding the wheel and what pip brings with it."""
    folder = tmp_path_factory.mktemp("wheel-venv")
    assert REPO not in folder.resolve().parents
    venv.EnvBuilder(with_pip=True, clear=True).create(folder)
    bindir = folder / ("Scripts" if os.name == "nt" else "bin")
    python = bindir / "python"
    t0 = time.perf_counter()
    proc = subprocess.run([str(python), "-m", "pip", "install", "--disable-pip-version-check",
                           "--no-input", "--retries", "2", "--timeout", "30",
                           str(dists["wheel"])], capture_output=True, text=True, timeout=1800,
                          env=_env(), cwd=folder)
    _network_or_fail(proc, "pip install of the wheel")
    wall = time.perf_counter() - t0
    print(f"\npip install of the wheel into a fresh venv: {wall:.0f} s")
    work = tmp_path_factory.mktemp("empty-folder")
    return {"python": python, "bin": bindir, "quadfmu": bindir / "quadfmu", "work": work,
            "venv": folder, "install_s": wall}


def _names(wheel: Path) -> list[str]:
    with zipfile.ZipFile(wheel) as z:
        return sorted(n for n in z.namelist() if ".dist-info/" not in n)


def test_the_wheel_carries_every_file_a_verb_reads(dists):
    names = set(_names(dists["wheel"]))
    for spec in FMUS:
        assert f"{DATA}/fmus/{spec.file_name}" in names
    for rel in ("assemblies/paper.toml", "assemblies/open_loop.toml",
                "studies/robust_table2.toml", "regress/manifest.json"):
        assert f"{DATA}/{rel}" in names, rel
    refs = {p.name for p in (REPO / "tests" / "data" / "regress").glob("*.csv")}
    assert {n.rpartition("/")[2] for n in names if n.startswith(f"{DATA}/regress/")} >= refs
    for name in ("mfismc_defaults.json", "mfismc_tuned.json", "baseline_gains.json"):
        assert f"controller_fmu/data/{name}" in names
    loader = REPO / "orchestrator" / "fmubuild" / "loader"
    if loader.is_dir():  # the FMUs' compiled loader travels too, whatever files it has
        for path in loader.rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts:
                assert path.relative_to(REPO).as_posix() in names, path
    with zipfile.ZipFile(dists["wheel"]) as z:  # the packaged FMUs are the checkout's
        for spec in FMUS:
            assert z.read(f"{DATA}/fmus/{spec.file_name}") == \
                (REPO / "fmus" / spec.file_name).read_bytes(), spec.name


def test_a_wheel_from_the_sdist_equals_one_from_the_checkout(dists):
    assert _names(dists["wheel"]) == _names(dists["direct"])


def _run(installed, *argv, timeout=600) -> subprocess.CompletedProcess:
    return subprocess.run([str(installed["quadfmu"]), *map(str, argv)], capture_output=True,
                          text=True, cwd=installed["work"], timeout=timeout,
                          env=_env(installed["bin"]))


def _site_files(installed) -> set[str]:
    out = subprocess.run([str(installed["python"]), "-c",
                          "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                         capture_output=True, text=True, check=True).stdout.strip()
    root = Path(out)
    return {p.relative_to(root).as_posix() for p in root.rglob("*")
            if "__pycache__" not in p.parts}


#: each verb briefly, from the empty folder (outputs under it): name -> argv
VERBS = {
    "simulate": ("simulate", "--t-end", "0.2", "--out", "sim"),
    "simulate-by-name": ("simulate", "--assembly", "open_loop", "--t-end", "0.2",
                         "--out", "sim-open"),
    "compare": ("compare", "--t-end", "0.3", "--seeds", "1", "--workers", "1", "--out", "cmp"),
    "identify": ("identify", "--t1", "1", "--max-iter", "1", "--out", "id"),
    "tune": ("tune", "--refly-only", "--t1", "0.5", "--refly", "1", "--workers", "1",
             "--out", "tune"),
    "tune-baselines": ("tune-baselines", "--baselines", "pid", "--t-end", "0.3", "--grid",
                       "1", "--fev-per-knob", "1", "--workers", "1", "--out", "tb"),
    "sweep": ("sweep", "robust_table2", "--runs", "1", "--t-end", "0.2", "--workers", "2",
              "--out", "sweep"),  # a LocalCluster, and no bokeh in a plain install
    "regress": ("regress", "--only", "Trajectory", "PositionPID", "--workers", "2"),
    "export-ssp": ("export-ssp", "--assembly", "paper", "--out", "paper.ssp"),
    "fmus": ("fmus", "--copy", "fmus-copy"),
    "info": ("info", "QuadrotorPlant"),
    "reproduce": ("reproduce", "--t-end", "0.2", "--seeds", "1", "--refly", "1",
                  "--study-runs", "1", "--out", "repro"),
}

#: the verbs that would rewrite the source tree: refused outside a checkout
REFUSED = {
    "build": ("build",),
    "regress --update": ("regress", "--update"),
    "identify --update-defaults": ("identify", "--t1", "0.1", "--update-defaults", "--out",
                                   "refused-id"),
    "tune --update-defaults": ("tune", "--update-defaults", "--out", "refused-tune"),
    "tune-baselines --update-defaults": ("tune-baselines", "--update-defaults", "--out",
                                         "refused-tb"),
}


def test_the_installed_copy_is_imported_from_the_venv(installed):
    proc = subprocess.run([str(installed["python"]), "-c",
                           "import json, orchestrator, controller_fmu; from orchestrator import "
                           "resources; print(json.dumps([orchestrator.__file__, "
                           "controller_fmu.__file__, str(resources.checkout()), "
                           "str(resources.fmu_dir())]))"],
                          capture_output=True, text=True, cwd=installed["work"], env=_env(),
                          check=True)
    orch, ctrl, top, fmus = json.loads(proc.stdout)
    venv_dir = installed["venv"].resolve()
    for path in (orch, ctrl, fmus):
        assert venv_dir in Path(path).resolve().parents, path
    assert top == "None" and REPO not in Path(orch).resolve().parents


def test_every_verb_runs_from_an_empty_folder(installed):
    work = installed["work"]
    before = _site_files(installed)
    with ThreadPoolExecutor(max_workers=2) as pool:  # the machine has two cores
        done = dict(zip(VERBS, pool.map(lambda argv: _run(installed, *argv), VERBS.values()),
                        strict=True))
    for name, proc in done.items():
        assert proc.returncode == 0, f"{name}: exit {proc.returncode}\n{proc.stderr[-4000:]}"
    venv_dir = installed["venv"].resolve()
    flown = json.loads((work / "sim" / "metrics.json").read_text())["fmus"]
    assert set(flown) == {"trajectory", "position", "attitude", "plant"}
    assert all(venv_dir in Path(p).parents for p in flown.values()), flown
    assert "Trajectory" in done["regress"].stdout and "DIFFERS" not in done["regress"].stdout
    assert "QuadrotorPlant" in done["info"].stdout and "noise_std" in done["info"].stdout
    assert (work / "paper.ssp").is_file() and (work / "sweep" / "runs.csv").is_file()
    assert "no dashboard (it needs bokeh" in done["sweep"].stderr, done["sweep"].stderr
    assert "dashboard:" not in done["sweep"].stderr
    assert sorted(p.name for p in (work / "fmus-copy").glob("*.fmu")) == \
        sorted(s.file_name for s in FMUS)
    summary = json.loads((work / "repro" / "summary.json").read_text())
    assert all(v["exit"] == 0 for k, v in summary.items() if k != "total_wall_s"), summary
    assert _site_files(installed) == before  # nothing written into the installation


def test_default_output_goes_under_the_current_folder(installed, tmp_path):
    proc = subprocess.run([str(installed["quadfmu"]), "simulate", "--t-end", "0.05"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300,
                          env=_env(installed["bin"]))
    assert proc.returncode == 0, proc.stderr
    runs = list((tmp_path / "results").glob("simulate-*"))
    assert len(runs) == 1 and (runs[0] / "report.md").is_file()


def test_verbs_that_rewrite_the_source_tree_refuse(installed):
    for name, argv in REFUSED.items():
        proc = _run(installed, *argv, timeout=300)
        assert proc.returncode == 2, f"{name}: exit {proc.returncode}\n{proc.stderr[-3000:]}"
        assert "not a checkout" in proc.stderr and "never writes into the installation" \
            in proc.stderr, f"{name}: {proc.stderr}"
        assert "Traceback" not in proc.stderr, name
    out = installed["work"] / "built"  # build under --out works
    proc = _run(installed, "build", "--only", "Trajectory", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert (out / "Trajectory.fmu").is_file()


def test_the_python_api_flies_the_packaged_paper_assembly(installed):
    code = ("from orchestrator.cosim import master\n"
            "rec = master.run('paper', t_end=0.1)\n"
            "print(len(rec), float(rec['plant.z'][-1]))\n")
    proc = subprocess.run([str(installed["python"]), "-c", code], capture_output=True,
                          text=True, cwd=installed["work"], env=_env(), timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows, z = proc.stdout.split()
    assert int(rows) == 101 and abs(float(z)) < 10
