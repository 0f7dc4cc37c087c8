"""Fixtures of the exchange tests: SSP archives are extracted into a session temp folder."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def ssp_cache(tmp_path_factory):
    """Point ``QUADFMU_CACHE`` (orchestrator.cosim.system.ssp_cache.cache_root) at a temp folder."""
    folder = tmp_path_factory.mktemp("quadfmu-cache")
    old = os.environ.get("QUADFMU_CACHE")
    os.environ["QUADFMU_CACHE"] = str(folder)
    yield folder
    if old is None:
        os.environ.pop("QUADFMU_CACHE", None)
    else:
        os.environ["QUADFMU_CACHE"] = old
