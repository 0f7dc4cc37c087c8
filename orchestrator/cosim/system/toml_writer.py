"""Writing an assembly as TOML (the format :mod:`.toml_reader` reads, and reads back to
an equal :class:`~orchestrator.cosim.system.model.Assembly`)."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from orchestrator.cosim.files import atomic_write
from orchestrator.cosim.system.model import Assembly

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

__all__ = ["dumps_assembly", "write_assembly"]

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key, ensure_ascii=False)


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)  # shortest round trip; 'inf', '-inf', 'nan' are TOML too
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def _relative_dir(folder: Path, base: Path) -> str:
    try:
        return Path(os.path.relpath(folder, base)).as_posix()
    except ValueError:  # another drive on Windows
        return folder.as_posix()


def dumps_assembly(assembly: Assembly, base_dir: str | os.PathLike = ".") -> str:
    """Return the TOML text of an assembly (``fmu_dir`` relative to ``base_dir``)."""
    exp = assembly.experiment
    fmu_dir = _relative_dir(Path(assembly.fmu_dir).resolve(), Path(base_dir).resolve())
    lines = [
        f"name = {_toml_value(assembly.name)}",
        f"description = {_toml_value(assembly.description)}",
        f"fmu_dir = {_toml_value(fmu_dir)}",
        "",
        "[experiment]",
        *([f"step = {_toml_value(exp.step)}"] if exp.step is not None else []),
        *([f"t_end = {_toml_value(exp.t_end)}"] if exp.t_end is not None else []),
        f"t_start = {_toml_value(exp.t_start)}",
        f"ordering = {_toml_value(exp.ordering)}",
    ]
    if exp.order:
        lines.append(f"order = {_toml_value(list(exp.order))}")
    for comp in assembly.components:
        lines += ["", f"[components.{comp.name}]", f"fmu = {_toml_value(comp.fmu)}"]
        if comp.role:
            lines.append(f"role = {_toml_value(comp.role)}")
        lines.append(f"every = {comp.every}")
        if not comp.feedthrough:
            lines.append("feedthrough = false")
        if comp.description:
            lines.append(f"description = {_toml_value(comp.description)}")
        if comp.parameters:
            lines += ["", f"[components.{comp.name}.parameters]"]
            lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in comp.parameters.items()]
    for conn in assembly.connections:
        signals = [o if o == i else f"{o}->{i}" for o, i in conn.signals]
        lines += [
            "",
            "[[connections]]",
            f"from = {_toml_value(conn.source)}",
            f"to = {_toml_value(conn.target)}",
            f"signals = {_toml_value(signals)}",
        ]
    if assembly.record is not None:
        lines += ["", "[record]", f"signals = {_toml_value(list(assembly.record))}"]
    return "\n".join(lines) + "\n"


def write_assembly(assembly: Assembly, path: str | os.PathLike) -> Path:
    """Write an assembly as TOML, atomically (temporary file, then ``os.replace``).

    ``fmu_dir`` is written relative to the new file's folder, so that the file reads
    back to an equal :class:`Assembly`.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    text = dumps_assembly(assembly, base_dir=path.parent)
    tomllib.loads(text)  # never write a file we cannot read back
    atomic_write(path, text)
    return path
