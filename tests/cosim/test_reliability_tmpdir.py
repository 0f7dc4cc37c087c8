"""FMUs extracted under a temporary folder whose path a file URI percent-encodes.

pythonfmu 0.7.0's wrapper strips ``file://`` from the resource location and decodes only
``%20``; fmpy passes ``Path.as_uri()``, so a ``TMPDIR`` holding ``ü`` or ``%`` made every
pythonfmu FMU crash the host (SIGSEGV) in ``fmi2Instantiate``. The master extracts under
a root whose path needs no escape and hands pythonfmu FMUs the location raw
(docs/tools.md, pythonfmu and percent-encoded paths).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from orchestrator.cosim.description import (
    FMUInfo,
    extraction_root,
    fmu_info,
    resource_location,
    uri_safe,
)
from orchestrator.cosim.instance import FMUInstance

REPO = Path(__file__).resolve().parents[2]
PLANT = REPO / "fmus" / "QuadrotorPlant.fmu"
HOSTILE = "x_ü%20y z"


@pytest.fixture
def hostile_tmp(tmp_path) -> Path:
    folder = tmp_path / HOSTILE
    folder.mkdir()
    return folder


def test_uri_safe_rule():
    assert uri_safe("/tmp/quadfmu_abc_12/resources")
    for bad in ("/tmp/x_ü", "/tmp/x%20y", "/tmp/x y", "/tmp/a#b"):
        assert not uri_safe(bad), bad


def test_an_unsafe_tmpdir_gives_a_safe_extraction_root(hostile_tmp, monkeypatch):
    monkeypatch.setenv("TMPDIR", str(hostile_tmp))
    monkeypatch.setattr("tempfile.tempdir", None)
    root = extraction_root()
    assert uri_safe(root) and root.is_dir()
    assert HOSTILE not in str(root)


def test_pythonfmu_gets_its_resource_location_raw():
    folder = Path("/tmp/quadfmu_Plant_ab12")
    assert resource_location(folder, True) == "file:///tmp/quadfmu_Plant_ab12/resources"
    assert resource_location(folder, False) == (folder / "resources").as_uri()
    info = FMUInfo(Path("x.fmu"), "m", "g", "m", None, {}, generation_tool="PythonFMU 0.7.0")
    assert info.is_pythonfmu


@pytest.mark.skipif(not PLANT.exists(), reason="fmus/ not built")
def test_simulate_with_tmpdir_holding_non_ascii_percent_and_space(hostile_tmp, tmp_path):
    env = dict(os.environ, TMPDIR=str(hostile_tmp))
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", "simulate", "--t-end", "0.05",
         "--out", str(out)],
        capture_output=True, text=True, env=env, cwd=REPO, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (out / "result.csv").stat().st_size > 0
    assert list(hostile_tmp.iterdir()) == []  # nothing extracted there, nothing left


_FMPY_RUN = textwrap.dedent("""
    import sys
    from fmpy import simulate_fmu
    fmu = sys.argv[1]
    if sys.argv[2] == "workaround":  # extract it yourself under a path that needs no escape
        import tempfile
        from fmpy import extract
        fmu = extract(fmu, tempfile.mkdtemp(dir="/tmp"))
    res = simulate_fmu(fmu, stop_time=0.01, output_interval=1e-3)
    print(len(res))
""")


@pytest.mark.skipif(not PLANT.exists() or os.name != "posix", reason="fmus/ not built")
def test_plain_fmpy_under_such_a_tmpdir(tmp_path):
    """Plain fmpy (no workaround): pythonfmu's own binary crashed the host (SIGSEGV) under
    any escaped path. Our loader decodes the URI before pythonfmu sees it (docs/hosts.md),
    so a non-ASCII character and a space now run; a folder holding a literal ``%20``, which
    pythonfmu would read as a space, is refused with a message, not a crash; the
    workaround runs there too."""
    for name, works in (("x_ü y", True), ("x%20y", False)):
        folder = tmp_path / name
        folder.mkdir()
        env = dict(os.environ, TMPDIR=str(folder))
        plain = subprocess.run([sys.executable, "-c", _FMPY_RUN, str(PLANT), "plain"],
                               capture_output=True, text=True, env=env, timeout=120)
        text = plain.stdout + plain.stderr
        if works:
            assert plain.returncode == 0 and plain.stdout.split()[-1] == "11", text[-2000:]
        else:
            assert plain.returncode == 1, f"exit {plain.returncode} (negative: a signal)"
            assert "Failed to instantiate model" in text, text[-2000:]
        fixed = subprocess.run([sys.executable, "-c", _FMPY_RUN, str(PLANT), "workaround"],
                               capture_output=True, text=True, env=env, timeout=120)
        assert fixed.returncode == 0, fixed.stderr[-2000:]


@pytest.mark.skipif(not PLANT.exists(), reason="fmus/ not built")
def test_sys_path_does_not_grow_over_20_cycles():
    info = fmu_info(PLANT)
    before = len(sys.path)
    for _ in range(20):
        with FMUInstance("plant", info) as inst:
            inst.setup_experiment(0.0, 1.0)
    assert len(sys.path) <= before + 1
