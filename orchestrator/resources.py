"""Where the files every verb reads come from: a checkout's folders, or the wheel's copies.

A checkout keeps its data where the project is known to keep it: ``fmus/``,
``assemblies/``, ``studies/`` and ``tests/data/regress/`` at the top of the tree. A wheel
carries copies of the same files under ``orchestrator/_data/`` (the build hook in
``setup.py`` copies them, following :data:`LAYOUT`), so that an installed quadfmu runs
every verb from any folder (docs/install.md). The relative layout is the same in both
places (``assemblies/paper.toml`` finds ``../fmus``; ``studies/robust_table2.toml`` finds
``../assemblies/paper.toml``).

Nothing here writes: the verbs that rewrite files of the source tree (``--update-defaults``,
``regress --update``, ``build`` into ``fmus/``) ask :func:`source_tree_refusal` first and
refuse outside a checkout.

This module imports only the standard library: ``setup.py`` loads it by file path to
read :data:`LAYOUT`, before any dependency is installed.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

#: the package folder, inside ``orchestrator``, that holds the data in a wheel
PACKAGED = "_data"

#: kind -> (folder in a checkout, relative to its top; the files that travel). One source
#: for ``setup.py`` (what the wheel carries) and for the look-ups below.
LAYOUT: dict[str, tuple[str, tuple[str, ...]]] = {
    "fmus": ("fmus", ("*.fmu",)),
    "assemblies": ("assemblies", ("*.toml",)),
    "studies": ("studies", ("*.toml",)),
    "regress": ("tests/data/regress", ("*.csv", "*.json", "*.md")),
}

#: what a checkout has at its top besides ``orchestrator/`` (how :func:`checkout` knows one)
_CHECKOUT_MARKS = ("pyproject.toml", "src/controller_fmu", "src/plant_fmu")

_HERE = Path(__file__).resolve().parent


class ResourceError(ValueError):
    """A name that is neither a file nor one of quadfmu's packaged files (the message
    names every place looked in)."""


def checkout() -> Path | None:
    """The top of the source tree this ``orchestrator`` is imported from, or None when it
    is an installed copy (a wheel in site-packages)."""
    top = _HERE.parent
    if all((top / mark).exists() for mark in _CHECKOUT_MARKS):
        return top
    return None


def data_dir(kind: str) -> Path:
    """The folder of one kind of data (a key of :data:`LAYOUT`): the checkout's when
    imported from one, else the wheel's copy under ``orchestrator/_data/``.

    The folder is returned even when it does not exist (an incomplete install): the
    look-ups that use it name it in their refusal.
    """
    if kind not in LAYOUT:
        raise KeyError(f"unknown kind of data {kind!r}; known: {', '.join(LAYOUT)}")
    top = checkout()
    if top is not None:
        return top / LAYOUT[kind][0]
    return _HERE / PACKAGED / kind


def fmu_dir() -> Path:
    """The folder of quadfmu's own FMUs (``fmus/`` in a checkout)."""
    return data_dir("fmus")


def packaged_fmus() -> dict[str, Path]:
    """quadfmu's own FMUs that are there: name -> file, sorted by name (the folder holds
    only the FMUs of the catalogue, :mod:`orchestrator.fmubuild.catalogue`)."""
    folder = fmu_dir()
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.glob("*.fmu")) if p.is_file()}


def results_dir() -> Path:
    """Where a verb writes when ``--out`` is not given: ``results/`` at the top of a
    checkout, else ``results/`` in the current folder (never into site-packages)."""
    top = checkout()
    return (top if top is not None else Path.cwd()) / "results"


def package_dir(package: str) -> Path:
    """The folder of an importable package (``controller_fmu``), found without importing
    it (the FMUs' packages import pythonfmu)."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise ResourceError(f"package {package!r} is not installed")
    return Path(next(iter(spec.submodule_search_locations))).resolve()


def controller_data(name: str) -> Path:
    """A data file of the controllers' package (``mfismc_defaults.json``, ...): in a
    checkout ``src/controller_fmu/data/NAME``, in a wheel the installed copy."""
    return package_dir("controller_fmu") / "data" / name


_SINGULAR = {"assemblies": "assembly", "studies": "study", "fmus": "FMU",
             "regress": "reference"}


def _named(text: str | os.PathLike, kind: str, suffixes: tuple[str, ...]) -> Path:
    """A path that exists, else the packaged file of that name (``paper`` or
    ``paper.toml``); a miss names both places looked in and the packaged names."""
    path = Path(text)
    if path.exists():
        return path
    folder = data_dir(kind)
    what = _SINGULAR[kind]
    names = sorted({p.stem for s in suffixes for p in folder.glob(f"*{s}")}) \
        if folder.is_dir() else []
    packaged = (f"packaged {kind}: {', '.join(names)}" if names
                else f"no packaged {kind} in {folder}")
    if len(path.parts) == 1 and str(text) not in ("", "."):
        stems = [path.name] if path.suffix.lower() in suffixes else \
            [path.name + s for s in suffixes]
        for stem in stems:
            if (folder / stem).is_file():
                return folder / stem
        raise ResourceError(
            f"{what} {str(text)!r} not found: no file {path.resolve()}, and no packaged "
            f"{what} {' or '.join(stems)} in {folder} ({packaged})")
    raise ResourceError(
        f"{what} file not found: {path.resolve()} (a bare name such as "
        f"{names[0] if names else 'NAME'!r} names a packaged {what}; {packaged})")


def assembly_file(text: str | os.PathLike) -> Path:
    """An assembly named by path (TOML or SSP) or by its packaged name (``paper``).

    Raises
    ------
    ResourceError
        Naming the path tried, the packaged folder and the packaged names.
    """
    return _named(text, "assemblies", (".toml", ".ssp"))


def study_file(text: str | os.PathLike) -> Path:
    """A study named by path or by its packaged name (``robust_table2``).

    Raises
    ------
    ResourceError
        Naming the path tried, the packaged folder and the packaged names.
    """
    return _named(text, "studies", (".toml",))


def source_tree_refusal(what: str, instead: str) -> str | None:
    """Why ``what`` (an action that rewrites a file of the source tree) cannot be done
    here, or None in a checkout. ``instead`` says what the user can do (a flag that
    writes elsewhere)."""
    if checkout() is not None:
        return None
    return (f"{what} rewrites a file of quadfmu's source tree, but this quadfmu is an "
            f"installed copy ({_HERE}), not a checkout: it never writes into the "
            f"installation; {instead}")


def shown(path: str | os.PathLike) -> str:
    """A path as messages show it: relative to the checkout's top when inside one
    (``src/controller_fmu/data/mfismc_tuned.json``), else absolute."""
    path = Path(path).resolve()
    top = checkout()
    if top is not None:
        try:
            return path.relative_to(top).as_posix()
        except ValueError:
            pass
    return str(path)
