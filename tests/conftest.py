"""Shared fixtures: the FMUs built from the current sources, once per session."""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

# pythonfmu from its installed package, before a test flies an FMU in this process: the
# first FMU flown would otherwise leave its bundled copy, which has no binaries, in
# sys.modules, and a later build in the process fails (docs/tools.md, Several FMUs in turn)
import pythonfmu.builder  # noqa: F401
from hypothesis import settings
from hypothesis.configuration import set_hypothesis_home_dir

#: hypothesis keeps nothing in the repository (the reproduce claim checks the work tree
#: stays untouched while other test processes run): no example database (the examples
#: are cheap to find again), and its other caches under the temporary folder
settings.register_profile("quadfmu", database=None)
settings.load_profile("quadfmu")
set_hypothesis_home_dir(Path(tempfile.gettempdir()) / "quadfmu-hypothesis")

REPO = Path(__file__).resolve().parent.parent
DRIVER = REPO / "tests" / "fmu" / "fmu_driver.py"
DATA = REPO / "tests" / "data"


def shared_root(tmp_path_factory) -> Path:
    """The temporary folder every test process of this session shares: under xdist each
    worker's basetemp is ``popen-gwN`` inside the session's folder, its parent."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def _sources_key() -> str:
    """A digest of what the FMUs are built from (src/ and the build code)."""
    digest = hashlib.sha256()
    for root in (REPO / "src", REPO / "orchestrator" / "fmubuild"):
        for path in sorted(root.rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                digest.update(str(path.relative_to(REPO)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]


def once_per_session(tmp_path_factory, name: str, make) -> Path:
    """``make(folder)`` once for all test processes of the session, under a file lock:
    the first process to come makes ``folder`` (``shared_root/name``), the others wait
    for it and reuse it. A ``make`` that failed leaves no folder, so each process that
    asks again tries again (and fails with its own message)."""
    root = shared_root(tmp_path_factory)
    folder = root / name
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not folder.is_dir():
            work = root / f"{name}.partial"
            shutil.rmtree(work, ignore_errors=True)
            work.mkdir()
            make(work)
            work.rename(folder)
    return folder


@dataclass(frozen=True)
class Build:
    """``quadfmu build --out folder`` of the working tree: the folder and what it said."""

    folder: Path
    stdout: str
    stderr: str


@pytest.fixture(scope="session")
def quadfmu_build(tmp_path_factory) -> Build:
    """Every FMU built from the working tree by ``quadfmu build`` in a real subprocess,
    once per session for all test processes (keyed by the sources' digest). Tests read
    the folder and never write into it (copy an FMU out to change it)."""

    def make(work: Path) -> None:
        out = work / "fmus"
        proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "build", "--out",
                               str(out)], capture_output=True, text=True, cwd=REPO,
                              timeout=900)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        (work / "stdout.txt").write_text(proc.stdout)
        (work / "stderr.txt").write_text(proc.stderr)

    folder = once_per_session(tmp_path_factory, f"quadfmu-build-{_sources_key()}", make)
    return Build(folder / "fmus", (folder / "stdout.txt").read_text(),
                 (folder / "stderr.txt").read_text())


@pytest.fixture(scope="session")
def built_fmus(quadfmu_build) -> dict:
    """Every available FMU built from the working tree into a temp folder: name -> path."""
    return {p.stem: p for p in sorted(quadfmu_build.folder.glob("*.fmu"))}


def drive(fmu: Path, job: dict, tmp: Path, timeout: float = 300) -> dict:
    """Run one FMU alone in a subprocess that never imports quadfmu (tests/fmu/fmu_driver.py).

    Returns the driver's record (see its docstring) with ``failure`` (dict or None),
    ``calls`` (``(call, status, time)`` tuples), ``counts`` and ``messages`` (``(status,
    category, message, call, time)`` tuples, the FMU's own log) decoded, and ``stdout``.
    """
    job = dict(job, fmu=str(fmu))
    jp, op = tmp / "job.json", tmp / "out.npz"
    jp.write_text(json.dumps(job))
    proc = subprocess.run([sys.executable, str(DRIVER), str(jp), str(op)], capture_output=True,
                          text=True, timeout=timeout, cwd=tmp)
    assert proc.returncode == 0, (
        f"driver crashed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    )
    with np.load(op, allow_pickle=True) as z:
        res = {k: z[k] for k in z.files}
    res["stdout"] = proc.stdout
    res["foreign"] = json.loads(str(res["foreign"]))
    res["failure"] = json.loads(str(res["failure"]))
    res["calls"] = [tuple(c) for c in json.loads(str(res["calls"]))]
    res["counts"] = json.loads(str(res["counts"]))
    res["messages"] = [tuple(m) for m in json.loads(str(res["messages"]))]
    res["outputs"] = [str(x) for x in res["outputs"]]
    return res


def _in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """With ``CI=true`` a skip is a failure: every test dependency is pinned in the
    ``test`` extra and CI reaches the package index, so a skip there hides a gap."""
    outcome = yield
    report = outcome.get_result()
    if _in_ci() and report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.outcome = "failed"
        report.longrepr = (f"skipped under CI=true, which counts as a failure "
                           f"(every test dependency is pinned in the test extra): {reason}")


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    """The same rule for a module skipped at collection (``importorskip`` at its top)."""
    outcome = yield
    report = outcome.get_result()
    if _in_ci() and report.skipped:
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.outcome = "failed"
        report.longrepr = f"skipped under CI=true, which counts as a failure: {reason}"
