"""quadfmu's FMU loader: its C source, its committed binary and the record that ties them.

Every quadfmu FMU's ``binaries/linux64/<model>.so`` is this loader, and pythonfmu's own
library ships beside it as ``<model>.pythonfmu.so`` (docs/hosts.md says why and what the
loader does). The loader is compiled once, by :func:`compile_loader` (``quadfmu build
--loader``), and committed with a record of the digest of its source, the compiler and the
flags; ``quadfmu build`` packs the committed binary into every FMU without a compiler, and
refuses it when its source changed since it was compiled.

The compilation is reproducible: no debug information, no build id, the source folder
mapped to ``.``, so the same compiler and source give the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from orchestrator.cosim.files import atomic_write

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "quadfmu_loader.c"
HEADERS = tuple(sorted((HERE / "fmi2").glob("*.h")))
BINARY = HERE / "quadfmu_loader.so"
RECORD = HERE / "quadfmu_loader.json"

#: how the committed binary is compiled; part of the source digest
FLAGS = ("-std=c11", "-O2", "-g0", "-Wall", "-Wextra", "-Wno-format-truncation", "-fPIC",
         "-shared", "-fvisibility=hidden", "-ffile-prefix-map={src}=.",
         "-Wl,--build-id=none", "-Wl,-z,noexecstack")
#: the suffix pythonfmu's library gets in binaries/linux64 (the loader takes its name)
WRAPPER_SUFFIX = ".pythonfmu.so"


class LoaderError(RuntimeError):
    """The committed loader does not match its source, or it cannot be compiled."""


def source_digest() -> str:
    """SHA-256 over the loader's source files (names and contents) and its flags."""
    h = hashlib.sha256()
    for rel, path in ((SOURCE.name, SOURCE), *((f"fmi2/{p.name}", p) for p in HEADERS)):
        h.update(rel.encode() + b"\0")
        h.update(path.read_bytes().replace(b"\r\n", b"\n") + b"\0")
    h.update(" ".join(FLAGS).encode())
    return h.hexdigest()


def compiler_version(cc: str = "cc") -> str:
    """The first line of ``cc --version``."""
    out = subprocess.run([cc, "--version"], capture_output=True, text=True, check=True)
    return out.stdout.splitlines()[0].strip()


def compile_to(out: Path, cc: str = "cc") -> None:
    """Compile the loader into ``out`` (reproducibly: see the module docstring)."""
    if shutil.which(cc) is None:
        raise LoaderError(f"no C compiler {cc!r} on PATH: install one (e.g. gcc) to recompile "
                          "the loader; `quadfmu build` alone packs the committed binary")
    with tempfile.TemporaryDirectory(prefix="quadfmu_loader_") as tmp:
        src = Path(tmp) / "src"
        (src / "fmi2").mkdir(parents=True)
        shutil.copyfile(SOURCE, src / SOURCE.name)
        for h in HEADERS:
            shutil.copyfile(h, src / "fmi2" / h.name)
        target = Path(tmp) / "out.so"
        flags = [f.format(src=src) for f in FLAGS]
        cmd = [cc, *flags, "-o", str(target), str(src / SOURCE.name)]
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=src,
                              env={**os.environ, "LC_ALL": "C"})
        if proc.returncode != 0:
            raise LoaderError(f"compiling the loader failed ({' '.join(cmd)}):\n{proc.stderr}")
        atomic_write(Path(out), target.read_bytes())


def compile_loader(cc: str = "cc") -> dict:
    """Recompile the committed loader and its record; return the record."""
    compile_to(BINARY, cc)
    record = {
        "source_sha256": source_digest(),
        "binary_sha256": hashlib.sha256(BINARY.read_bytes()).hexdigest(),
        "compiler": compiler_version(cc),
        "flags": list(FLAGS),
    }
    atomic_write(RECORD, (json.dumps(record, indent=2) + "\n").encode())
    return record


def record() -> dict:
    """The committed record (source digest, binary digest, compiler, flags)."""
    try:
        return json.loads(RECORD.read_text())
    except (OSError, ValueError) as e:
        raise LoaderError(f"{RECORD}: cannot read the loader's record ({e}): run "
                          "`quadfmu build --loader`") from e


def committed_binary() -> bytes:
    """The committed loader, once checked against its record and its source.

    Raises
    ------
    LoaderError
        when the source changed since the binary was compiled, or the binary is not the
        one recorded.
    """
    rec = record()
    if rec.get("source_sha256") != source_digest():
        raise LoaderError(f"{SOURCE.name} (or its headers or flags) changed since "
                          f"{BINARY.name} was compiled: run `quadfmu build --loader`")
    data = BINARY.read_bytes()
    if hashlib.sha256(data).hexdigest() != rec.get("binary_sha256"):
        raise LoaderError(f"{BINARY} is not the binary its record names: run "
                          "`quadfmu build --loader`")
    return data
