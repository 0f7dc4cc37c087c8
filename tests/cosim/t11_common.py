"""Shared helpers of the issue-11 tests (test FMUs and small assemblies)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "fmu_src"))

import qf_t11_build  # noqa: E402
import qf_test_build  # noqa: E402


def t11_fmus(tmp_path_factory) -> dict[str, Path]:
    """The issue-11 FMUs and the master's test FMUs, in one folder."""
    folder = tmp_path_factory.mktemp("t11_fmus")
    fmus = dict(qf_t11_build.build_t11_fmus(folder))
    for key, path in qf_test_build.build_test_fmus(folder).items():
        fmus.setdefault(key, path)
    return fmus
