"""Every position baseline closes the loop, and a swap by flag equals a swap by file.

The FMUs are built from the working tree (``built_fmus``), so the baselines fly their
default parameters: the gains of ``src/controller_fmu/data/baseline_gains.json``.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator.fmubuild.catalogue import BASELINES
from orchestrator.study import metrics
from orchestrator.study.common import PAPER_ASSEMBLY, POSITION_FMUS, Flight, fly

START = np.array([0.45, 0.05, 0.45])  # the plant's default (paper) initial position
TARGET = START + np.array([0.6, -0.48, 0.64])  # 1 m away
HOVER = {"trajectory.shape": 3, "trajectory.cx": TARGET[0], "trajectory.cy": TARGET[1],
         "trajectory.cz": TARGET[2], "trajectory.psi_c": 0.2}


@pytest.fixture(scope="module")
def fmu_dir(built_fmus):
    return str(next(iter(built_fmus.values())).parent)


@pytest.fixture(scope="module")
def hover_runs(fmu_dir):
    return {b: fly(Flight(position=b, attitude="mfismc", params=HOVER, t_end=6.0,
                          fmu_dir=fmu_dir)) for b in BASELINES}


def test_hover_targets_are_1m_from_the_plants_start(built_fmus):
    """START is the built plant's default initial position, so this module's hover step is
    1 m long; so is the tuning's stability check (docs/experiments.md, Baseline tuning: a 1 m
    hover-step check) from the tuning flight's initial position."""
    from fmpy import read_model_description

    from orchestrator.study.tune_baselines import CHECK_FLIGHT, TUNING_FLIGHT

    md = read_model_description(str(built_fmus["QuadrotorPlant"]), validate=False)
    starts = {v.name: float(v.start) for v in md.modelVariables if v.name in ("x0", "y0", "z0")}
    assert_allclose([starts[k] for k in ("x0", "y0", "z0")], START, rtol=0, atol=0)
    assert_allclose(np.linalg.norm(TARGET - START), 1.0, rtol=1e-12)
    check_start = [CHECK_FLIGHT[f"plant.{a}0"] for a in "xyz"]
    assert check_start == [TUNING_FLIGHT[f"plant.{a}0"] for a in "xyz"]
    check_target = [CHECK_FLIGHT[f"trajectory.c{a}"] for a in "xyz"]
    assert CHECK_FLIGHT["trajectory.shape"] == 3  # hover
    assert_allclose(np.linalg.norm(np.subtract(check_target, check_start)), 1.0, rtol=1e-12)


@pytest.mark.parametrize("name", BASELINES)
def test_baseline_flies_to_a_hover_point(hover_runs, name):
    rec = hover_runs[name]
    pe = metrics.position_errors(rec)
    dist = np.sqrt(sum(pe[a] ** 2 for a in "xyz"))
    t = rec["time"]
    assert dist[0] == pytest.approx(1.0, rel=1e-9)
    assert dist.max() < 1.3  # no large overshoot
    assert dist[t >= 4.0].max() < 0.05  # arrived within 5 cm by 4 s
    assert dist[-1] < 0.02
    m = metrics.compute(rec, m=1.5)
    assert m["saturated_steps_after_1s"] == 0
    assert m["max_abs_epsi_after_2s"] < 0.01  # the attitude loop holds psi_c
    speed = np.sqrt(sum(np.asarray(rec[f"plant.v{a}"], float)[-1] ** 2 for a in "xyz"))
    assert speed < 0.05


@pytest.mark.parametrize("name", [*BASELINES, "asmc"])
def test_swap_by_flag_equals_swap_by_file(fmu_dir, tmp_path, name):
    text = PAPER_ASSEMBLY.read_text(encoding="utf-8")
    old = 'fmu = "PositionASMC.fmu"'
    assert text.count(old) == 1
    copy = tmp_path / f"paper_{name}.toml"
    copy.write_text(text.replace(old, f'fmu = "{POSITION_FMUS[name]}"'), encoding="utf-8")
    by_flag = fly(Flight(position=name, t_end=0.5, fmu_dir=fmu_dir))
    by_file = fly(Flight(assembly=str(copy), t_end=0.5, fmu_dir=fmu_dir))
    assert by_flag.dtype == by_file.dtype
    for c in by_flag.dtype.names:
        assert np.array_equal(by_flag[c], by_file[c], equal_nan=True), c
    # the swap took: the baselines differ from the paper's controller
    if name != "asmc":
        paper = fly(Flight(t_end=0.5, fmu_dir=fmu_dir))
        assert not np.array_equal(paper["position.T"], by_flag["position.T"], equal_nan=True)


def test_flown_defaults_are_the_committed_gains(fmu_dir):
    """The FMUs built from this tree declare baseline_gains.json as their defaults."""
    from orchestrator.study.compare import CompareOptions, baseline_gains_flown

    g = baseline_gains_flown(CompareOptions(out="unused", fmu_dir=fmu_dir))
    assert g["stale"] == []
    assert g["flown"] == {law: g["committed"][law] for law in BASELINES}
