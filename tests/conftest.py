"""Shared fixtures: the FMUs built from the current sources, once per session."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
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


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory) -> dict:
    """Every available FMU built from the working tree into a temp folder: name -> path."""
    from orchestrator.fmubuild import build

    out = tmp_path_factory.mktemp("fmus")
    paths = build.build_all(out)
    return {p.stem: p for p in paths}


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
