"""Shared helpers of the issue-11 tests: the test FMUs, built once per process into one
folder (the issue-11 FMUs and copies of the master's test FMUs side by side)."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "fmu_src"))

import qf_t11_build  # noqa: E402
import qf_test_build  # noqa: E402

_fmus: dict[str, Path] = {}


def t11_fmus(tmp_path_factory) -> dict[str, Path]:
    """The issue-11 FMUs and the master's test FMUs, in one folder (once per process)."""
    if not _fmus:
        built = qf_t11_build.build_t11_fmus(tmp_path_factory.mktemp("t11_fmus"))
        folder = next(iter(built.values())).parent
        _fmus.update(built)
        for key, path in qf_test_build.build_test_fmus(folder).items():
            if path.parent != folder:  # built earlier in this process, elsewhere
                shutil.copy2(path, folder / path.name)
            _fmus.setdefault(key, folder / path.name)
    return dict(_fmus)
