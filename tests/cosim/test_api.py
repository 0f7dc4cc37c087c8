"""The README's Python API: ``from orchestrator import master`` is the co-simulation core's
master, and ``master.run`` on the paper's assembly gives a structured array, time first."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose

REPO = Path(__file__).resolve().parents[2]


def test_readme_python_api():
    from orchestrator import master
    from orchestrator.cosim import master as core_master

    assert master is core_master
    rec = master.run(str(REPO / "assemblies" / "paper.toml"), params={"plant.m": 1.6},
                     t_end=0.02)
    assert rec.dtype.names[0] == "time" and "plant.z" in rec.dtype.names
    assert_allclose(rec["time"], np.arange(21) * 1e-3, rtol=0, atol=1e-15)
    assert np.all(np.isfinite(rec["plant.z"]))


def test_unknown_attribute_is_an_attribute_error():
    import orchestrator

    try:
        orchestrator.no_such_thing  # noqa: B018
    except AttributeError as e:
        assert "no_such_thing" in str(e)
    else:  # pragma: no cover
        raise AssertionError("orchestrator.no_such_thing did not raise")
