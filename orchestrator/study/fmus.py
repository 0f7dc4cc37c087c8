"""``quadfmu fmus``: the FMUs this quadfmu carries, listed or copied out for other tools.

An installed quadfmu keeps its FMUs inside the installation (docs/install.md); this verb
names them (file, role, size, build) and copies them into a folder of the user's, where
any FMI tool (or an assembly of one's own, by ``fmu_dir``) can use them. It lists the
packaged assemblies and studies too, the names ``--assembly`` and ``quadfmu sweep`` take.
"""

from __future__ import annotations

import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

from orchestrator import resources
from orchestrator.cosim.files import atomic_write_with
from orchestrator.study.verbs import add_options, option, options_from_args


def _rows() -> list[tuple[str, str, str, int, str]]:
    """(file, role, --position/--attitude key, bytes, build) of every packaged FMU."""
    from orchestrator.cosim.system.lookup import fmu_build
    from orchestrator.fmubuild.catalogue import FMUS

    specs = {s.name: s for s in FMUS}
    rows = []
    for name, path in resources.packaged_fmus().items():
        spec = specs.get(name)
        key = f"--{spec.role} {spec.key}" if spec is not None and spec.key else ""
        build = fmu_build(path) or "?"
        rows.append((path.name, spec.role if spec else "", key, path.stat().st_size,
                     build[:12]))
    return rows


def _names(kind: str, suffix: str) -> str:
    folder = resources.data_dir(kind)
    names = sorted(p.stem for p in folder.glob(f"*{suffix}")) if folder.is_dir() else []
    return ", ".join(names) or "none"


@dataclass(frozen=True)
class FmusOptions:
    """What ``quadfmu fmus`` does: list the packaged FMUs (default), print their paths, or
    copy them into a folder.

    Attributes
    ----------
    copy : str or None
        Copy every packaged FMU into this folder (made if needed).
    force : bool
        With ``copy``: replace FMU files already there.
    paths : bool
        Print only the FMU files' paths, one a line.
    """

    copy: str | None = option(None, "copy every packaged FMU into DIR (made if needed)",
                              metavar="DIR")
    force: bool = option(False, "with --copy: replace FMU files already in DIR")
    paths: bool = option(False, "print only the FMU files' paths, one a line (for scripts)")


def cmd_fmus(args, stop=None) -> int:
    """Run ``quadfmu fmus`` from its flags."""
    return run(options_from_args(FmusOptions, args), stop=stop)


def run(options: FmusOptions, stop=None) -> int:
    """List the packaged FMUs, or copy them (``copy``); returns the exit code."""
    from orchestrator.study.verbs import usage_error


    folder = resources.fmu_dir()
    found = resources.packaged_fmus()
    if not found:
        print(f"quadfmu fmus: no FMUs in {folder}: this quadfmu is incomplete (reinstall "
              "it, or `quadfmu build` in a checkout)", file=sys.stderr)
        return 1
    if options.paths:
        for path in found.values():
            print(path)
        return 0
    if options.copy is not None:
        out = Path(options.copy)
        if out.exists() and not out.is_dir():
            return usage_error(f"--copy {out}: a file, not a folder")
        if out.resolve() == folder.resolve():
            return usage_error(f"--copy {out}: that is where the FMUs are")
        clash = [p.name for p in found.values() if (out / p.name).exists()]
        if clash and not options.force:
            return usage_error(f"--copy {out}: already holds {', '.join(clash)}; give "
                               "--force to replace them")
        out.mkdir(parents=True, exist_ok=True)
        for path in found.values():  # replaced atomically: a link there is not followed
            with path.open("rb") as source:
                atomic_write_with(out / path.name, lambda h, s=source: shutil.copyfileobj(s, h))
        print(f"copied {len(found)} FMUs from {folder} to {out}")
        return 0
    rows = _rows()
    width = max(len(r[0]) for r in rows)
    print(f"{len(rows)} FMUs in {folder}:")
    for file, role, key, size, build in rows:
        print(f"  {file:<{width}}  {role:<10} {key:<17} {size / 1e3:7.0f} kB  build {build}")
    print(f"assemblies (--assembly NAME): {_names('assemblies', '.toml')}; "
          f"studies (quadfmu sweep NAME): {_names('studies', '.toml')}")
    return 0


def register(subparsers) -> None:
    """Add the ``fmus`` verb."""
    p = subparsers.add_parser(
        "fmus", help="list the FMUs this quadfmu carries, or copy them to a folder",
        description=__doc__.split("\n\n")[0])
    add_options(p, FmusOptions)
    p.set_defaults(func=cmd_fmus)
