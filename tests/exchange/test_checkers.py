"""Every FMU passes fmu-manipulation-toolbox's checker (``fmutool -input X.fmu -check``).

fmpy's validator is run on every FMU in tests/fmu/test_build.py. fmutool is more lenient
(docs/tools.md, Other tools) but checks FMI-2 semantics fmpy does not; a deliberately
broken FMU shows that
the check is not vacuous.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # a cross-tool check (fmutool)

pytest.importorskip("fmu_manipulation_toolbox")

FMUTOOL = [sys.executable, "-c", "import sys; from fmu_manipulation_toolbox.cli.fmutool "
           "import fmutool; sys.argv[0] = 'fmutool'; sys.exit(fmutool())"]


def check(fmu: Path) -> tuple[int, str]:
    proc = subprocess.run([*FMUTOOL, "-input", str(fmu), "-check"], capture_output=True,
                          text=True, timeout=120)
    return proc.returncode, proc.stdout + proc.stderr


def test_every_fmu_passes_fmutool_check(built_fmus):
    names = sorted(built_fmus)
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = dict(zip(names, pool.map(lambda n: check(built_fmus[n]), names),
                           strict=True))
    for name, (code, log) in results.items():
        problems = [line for line in log.splitlines()
                    if line.startswith(("ERROR", "WARNING", "CRITICAL"))]
        assert code == 0 and not problems, f"{name}: fmutool -check:\n{log}"
        assert "seems to be compliant with FMI-2.0" in log, f"{name}:\n{log}"
        assert "No semantic error" in log, f"{name}:\n{log}"


def test_fmutool_check_catches_a_broken_fmu(built_fmus, tmp_path):
    """Outputs declared initial="exact" without a start value break FMI-2 §2.2.7."""
    source = built_fmus["Trajectory"]
    broken = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'causality="output" variability="continuous" '
                                    b'initial="calculated"',
                                    b'causality="output" variability="continuous" '
                                    b'initial="exact"')
            dst.writestr(item, data)
    code, log = check(broken)
    assert code != 0 and "a start value is required" in log, log
