"""The FMU assembly equals the same laws run in-process (no FMI), value for value."""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.cosim import master
from orchestrator.cosim.master import RunOptions
from orchestrator.fmubuild.inprocess import run_inprocess
from orchestrator.study.common import PAPER_ASSEMBLY


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_fmu_assembly_equals_inprocess_laws(built_fmus, ordering):
    fmu_dir = next(iter(built_fmus.values())).parent
    params = {"plant.noise_std": 0.005, "plant.seed": 11, "position.preset": 1}
    opts = RunOptions(params=params, t_end=1.0, ordering=ordering, fmu_dir=fmu_dir)
    via_fmi = master.run(PAPER_ASSEMBLY, params=params, t_end=1.0, ordering=ordering,
                         fmu_dir=fmu_dir)
    direct = run_inprocess(PAPER_ASSEMBLY, opts)
    assert via_fmi.dtype == direct.dtype
    for name in via_fmi.dtype.names:
        a, b = via_fmi[name], direct[name]
        assert np.array_equal(a, b, equal_nan=True), name
