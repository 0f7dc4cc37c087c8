"""One run request from the CLI through the studies to the master, and the stop object
handed down (issue 19, items 2 and 3).

- ``--step`` is the step everywhere ``--dt`` was; ``--dt`` still works and says on stderr
  that it is deprecated (a real ``quadfmu`` subprocess), and both with different values are
  a usage error naming both;
- ``Flight.step`` (``dt=`` warns) becomes one ``RunOptions`` (:meth:`Flight.request`);
- a flight in this process stops when the stop object it is given is set, and the
  in-process executor hands the caller's stop to each task and starts none once it is set
  (real FMUs, a real Executor).
"""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator.cosim import master
from orchestrator.cosim.record import read_csv
from orchestrator.study.common import Flight, fly
from orchestrator.study.executor import Executor

REPO = Path(__file__).resolve().parents[2]
needs_fmus = pytest.mark.skipif(not (REPO / "fmus" / "QuadrotorPlant.fmu").exists(),
                                reason="fmus/ not built")


def quadfmu(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=REPO)


@needs_fmus
@pytest.mark.parametrize("flag", ["--step", "--dt"])
def test_step_and_its_deprecated_alias_set_the_step(tmp_path, flag):
    from orchestrator.cosim.system.load import load_assembly

    proc = quadfmu("export-ssp", flag, "0.002", "--out", tmp_path / "x.ssp")
    assert proc.returncode == 0, proc.stderr[-2000:]
    deprecated = "quadfmu: --dt is deprecated: use --step"
    assert (deprecated in proc.stderr) == (flag == "--dt"), proc.stderr[-2000:]
    assert load_assembly(tmp_path / "x.ssp", check=False).experiment.step == 0.002


@needs_fmus
@pytest.mark.slow
def test_simulate_flies_the_step_its_deprecated_alias_gives(tmp_path):
    proc = quadfmu("simulate", "--t-end", "0.02", "--dt", "0.002", "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "quadfmu: --dt is deprecated: use --step" in proc.stderr
    rec = read_csv(tmp_path / "result.csv")
    assert_allclose(np.diff(rec["time"]), 0.002, rtol=1e-12, atol=0)
    assert len(rec) == 11


def test_step_and_a_different_dt_are_a_usage_error(tmp_path):
    proc = quadfmu("export-ssp", "--step", "0.001", "--dt", "0.002", "--out",
                   tmp_path / "x.ssp")
    assert proc.returncode == 2
    assert "--step 0.001 and its deprecated alias --dt 0.002 differ" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "x.ssp").exists()


def test_flight_step_is_one_run_request():
    f = Flight(params={"plant.m": 1.6}, t_end=2.0, step=0.002, ordering="jacobi",
               record=("plant.*",))
    r = f.request(progress=True)
    assert isinstance(r, master.RunOptions)
    assert (r.params, r.t_end, r.step, r.ordering, r.record, r.progress) == (
        {"plant.m": 1.6}, 2.0, 0.002, "jacobi", ("plant.*",), True)
    assert Flight().request().params is None  # no overrides: the assembly's


def test_flight_dt_is_a_deprecated_alias_of_step():
    with pytest.warns(DeprecationWarning, match=r"Flight\(dt=\.\.\.\) is deprecated"):
        f = Flight(dt=0.004)
    assert f.step == 0.004 and f.request().step == 0.004
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert Flight(step=0.004) == f  # the alias leaves no trace in the flight
    with pytest.raises(TypeError, match="differ"), pytest.warns(DeprecationWarning):
        Flight(step=0.001, dt=0.002)


@needs_fmus
def test_a_flight_stops_when_its_stop_object_is_set():
    stop = master.StopFlag()
    stop.signal = 2  # as the CLI's handler sets it on SIGINT
    with pytest.raises(master.Interrupted) as got:
        fly(Flight(t_end=5.0), stop=stop)
    assert got.value.signal == 2
    assert got.value.time is not None and got.value.time < 5.0
    rec = fly(Flight(t_end=0.01))  # without a stop object nothing stops it
    assert len(rec) == 11


def _seen(item, stop=None):
    """A task: the stop object the executor handed it."""
    return item, stop


def test_the_in_process_executor_hands_the_stop_to_each_task():
    stop = master.StopFlag()
    with Executor(workers=1, stop=stop) as ex:
        assert ex.in_process
        assert ex.map(_seen, [1, 2]) == [(1, stop), (2, stop)]
        stop.signal = 15
        with pytest.raises(master.Interrupted) as got:
            ex.map(_seen, [3])
    assert got.value.signal == 15
    with Executor(workers=1) as ex:  # no stop object: the task is called as fn(item)
        assert ex.map(_seen, [4]) == [(4, None)]


def test_dt_warns_a_python_caller_of_the_cli(capsys):
    from orchestrator.cli import make_parser

    with pytest.warns(DeprecationWarning, match="--dt is deprecated: use --step"):
        args = make_parser().parse_args(["export-ssp", "--dt", "0.004", "--out", "x.ssp"])
    assert args.step == 0.004
    assert "quadfmu: --dt is deprecated: use --step" in capsys.readouterr().err
