"""The C loader every FMU's linux64 binary starts with: committed binary against its source,
reproducible compilation, what the build packs, and what the binary needs from its host."""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
import pythonfmu

from orchestrator.fmubuild import loader

WRAPPER = (Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64"
           / "libpythonfmu-export.so")


def test_committed_loader_matches_its_source():
    """`quadfmu build --loader` was run after the last change of the source, headers or
    flags (otherwise: run it and commit quadfmu_loader.so and .json)."""
    rec = loader.record()
    assert rec["source_sha256"] == loader.source_digest()
    assert rec["binary_sha256"] == hashlib.sha256(loader.BINARY.read_bytes()).hexdigest()
    assert loader.committed_binary() == loader.BINARY.read_bytes()


def test_a_changed_source_is_refused(tmp_path, monkeypatch):
    changed = tmp_path / "quadfmu_loader.c"
    changed.write_bytes(loader.SOURCE.read_bytes() + b"\n/* edited */\n")
    monkeypatch.setattr(loader, "SOURCE", changed)
    with pytest.raises(loader.LoaderError, match=r"changed since quadfmu_loader\.so was "
                                                 r"compiled: run `quadfmu build --loader`"):
        loader.committed_binary()


def test_compilation_is_reproducible(tmp_path):
    """With the recorded compiler, a fresh compilation gives the committed bytes."""
    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    version = loader.compiler_version()
    if version != loader.record()["compiler"]:
        pytest.skip(f"compiler {version!r} is not the recorded {loader.record()['compiler']!r}")
    again = tmp_path / "again.so"
    loader.compile_to(again)
    assert again.read_bytes() == loader.BINARY.read_bytes()


def test_loader_needs_no_python_symbols():
    """It must load in a process without Python: no undefined Py* symbol, no libpython."""
    nm = subprocess.run(["nm", "-D", "--undefined-only", str(loader.BINARY)],
                        capture_output=True, text=True, check=True).stdout
    assert not [s for s in nm.split() if s.startswith(("Py", "_Py"))], nm
    needed = subprocess.run(["readelf", "-d", str(loader.BINARY)], capture_output=True,
                            text=True, check=True).stdout
    assert "libpython" not in needed
    wrapper = subprocess.run(["nm", "-D", "--undefined-only", str(WRAPPER)],
                             capture_output=True, text=True, check=True).stdout
    assert "_Py_NoneStruct" in wrapper  # why the loader exists


def test_loader_exports_what_the_wrapper_exports():
    def exported(path):
        out = subprocess.run(["nm", "-D", "--defined-only", str(path)], capture_output=True,
                             text=True, check=True).stdout
        return {line.split()[-1] for line in out.splitlines()
                if line.split()[-1].startswith(("fmi2", "finalizePythonInterpreter"))}

    assert exported(loader.BINARY) == exported(WRAPPER)


def test_every_fmu_packs_the_loader_and_pythonfmus_library(built_fmus):
    committed = loader.BINARY.read_bytes()
    wrapper = WRAPPER.read_bytes()
    for name, path in built_fmus.items():
        with zipfile.ZipFile(path) as z:
            binaries = sorted(n for n in z.namelist() if n.startswith("binaries/linux64/"))
            assert binaries == [f"binaries/linux64/{name}.pythonfmu.so",
                                f"binaries/linux64/{name}.so"], name
            assert z.read(f"binaries/linux64/{name}.so") == committed, name
            assert z.read(f"binaries/linux64/{name}.pythonfmu.so") == wrapper, name
            # win64 keeps pythonfmu's own binary (docs/hosts.md)
            assert z.read(f"binaries/win64/{name}.dll") == (WRAPPER.parent.parent / "win64"
                                                            / "pythonfmu-export.dll").read_bytes()
