"""``quadfmu fmus``: the packaged FMUs listed (file, role, key, build) and copied out."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from orchestrator import resources
from orchestrator.cosim.system.lookup import fmu_build
from orchestrator.fmubuild.catalogue import FMUS


def quadfmu(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", "fmus", *map(str, args)],
                          capture_output=True, text=True, timeout=120, cwd=cwd)


def test_lists_every_packaged_fmu_with_its_role_and_build(tmp_path):
    proc = quadfmu(cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == f"{len(FMUS)} FMUs in {resources.fmu_dir()}:"
    for spec in FMUS:
        line = next(x for x in lines if x.split()[:1] == [spec.file_name])
        assert spec.role in line
        assert f"build {fmu_build(resources.fmu_dir() / spec.file_name)[:12]}" in line
        if spec.key:
            assert f"--{spec.role} {spec.key}" in line
    assert "assemblies (--assembly NAME): open_loop, paper" in lines[-1]
    assert "studies (quadfmu sweep NAME): robust_table2" in lines[-1]
    paths = quadfmu("--paths", cwd=tmp_path).stdout.split()
    assert paths == [str(resources.fmu_dir() / f"{n}.fmu") for n in sorted(s.name for s in FMUS)]


def test_copies_them_out_and_refuses_to_overwrite_unasked(tmp_path):
    out = tmp_path / "mine"
    proc = quadfmu("--copy", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for spec in FMUS:
        assert (out / spec.file_name).read_bytes() == \
            (resources.fmu_dir() / spec.file_name).read_bytes()
    (out / "Trajectory.fmu").write_bytes(b"mine")
    again = quadfmu("--copy", out, cwd=tmp_path)
    assert again.returncode == 2 and "already holds" in again.stderr and "--force" in again.stderr
    assert (out / "Trajectory.fmu").read_bytes() == b"mine"
    forced = quadfmu("--copy", out, "--force", cwd=tmp_path)
    assert forced.returncode == 0, forced.stderr
    assert (out / "Trajectory.fmu").read_bytes() == \
        (resources.fmu_dir() / "Trajectory.fmu").read_bytes()
    file = tmp_path / "a-file"
    file.write_text("x")
    bad = quadfmu("--copy", file, cwd=tmp_path)
    assert bad.returncode == 2 and "a file, not a folder" in bad.stderr
    assert "Traceback" not in bad.stderr
