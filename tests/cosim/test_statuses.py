"""Issue 11, points 3 and 7: fmi2Warning goes on; an FMU may end the simulation itself.

``QfT11CStatus`` (C, fmu_src/qf_t11_cstatus.c) returns fmi2Warning every
``warn_every``-th step and fmi2Error from ``error_at``; ``QfT11Stop`` (pythonfmu) returns
False from ``do_step`` at ``stop_at`` without logging an error (pythonfmu then reports
fmi2Terminated); ``QfTestFault`` logs an error before it returns False (a failure).
"""

from __future__ import annotations

import logging
import math

import pytest

from orchestrator.cosim.master import RunOptions, SimulationError, execute, prepare, run
from orchestrator.cosim.system.model import Assembly, Component, Connection, Experiment
from tests.cosim.t11_common import t11_fmus

H, N = 0.1, 10


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return t11_fmus(tmp_path_factory)


def with_c(fmus, ordering="gauss-seidel", **params) -> Assembly:
    return Assembly(
        name="cstatus",
        experiment=Experiment(step=H, t_end=N * H, ordering=ordering, order=("s", "c")),
        components=(Component("s", fmus["source"].name),
                    Component("c", fmus["cstatus"].name, parameters=params)),
        connections=(Connection("s", "c", (("y", "u"),)),),
        record=("s.y", "c.y"),
        fmu_dir=fmus["source"].parent,
    )


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_warning_goes_on_is_logged_and_counted(fmus, ordering, caplog):
    caplog.set_level(logging.WARNING, logger="orchestrator.cosim")
    outcome = execute(prepare(with_c(fmus, ordering, warn_every=3), RunOptions()))
    assert outcome.ended_by is None
    assert outcome.record["c.y"].tolist() == [0.0] + [float(k) for k in range(1, N + 1)]
    assert [(w.component, w.call, w.time) for w in outcome.warnings] == [
        ("c", "fmi2DoStep", k * H) for k in (2, 5, 8)]
    assert "cstatus (c): warning at step 3" in outcome.warnings[0].reason
    logged = [r.getMessage() for r in caplog.records if r.name == "orchestrator.cosim"]
    assert len(logged) == 3 and "returned Warning at t = 0.2 s" in logged[0]


def test_error_stops_the_run_with_the_fmus_reason(fmus):
    with pytest.raises(SimulationError) as info:
        run(with_c(fmus, error_at=0.5))
    err = info.value
    assert (err.component, err.call, err.time) == ("c", "fmi2DoStep", 0.5)
    assert "returned Error" in str(err) and "cstatus (c): error at t=0.5" in err.reason
    assert len(err.result) == 6


def stopping(fmus, ordering, order=("st", "c", "s")) -> Assembly:
    return Assembly(
        name="stop",
        experiment=Experiment(step=H, t_end=N * H, ordering=ordering, order=order),
        components=(
            Component("s", fmus["source"].name),
            Component("st", fmus["stop"].name, parameters={"stop_at": 0.5}),
            Component("c", fmus["gain"].name, parameters={"k": 2.0}),
        ),
        connections=(Connection("s", "c", (("y", "u"),)),),
        record=("s.y", "st.y", "c.y"),
        fmu_dir=fmus["source"].parent,
    )


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("order", [("st", "c", "s"), ("s", "c", "st")])
def test_an_fmu_that_ends_the_simulation_stops_it_cleanly(fmus, ordering, order):
    outcome = execute(prepare(stopping(fmus, ordering, order), RunOptions()))
    assert (outcome.ended_by, outcome.ended_at) == ("st", 0.5)
    r = outcome.record
    assert r["time"].tolist() == [k * H for k in range(6)]  # t_0 ... t_5 reached
    assert r["st.y"].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert r["s.y"].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    ahead = ordering == "gauss-seidel" and order.index("s") < order.index("c")
    assert r["c.y"][:5].tolist() == [2.0 * (k + ahead) for k in range(5)]
    assert math.isnan(r["c.y"][5])  # interval column of the last row
    assert "end of the experiment at t=0.5" in outcome.reason
    assert len(run(stopping(fmus, ordering, order))) == 6  # run() returns those rows


def test_discard_after_an_error_message_stays_a_failure(fmus):
    asm = Assembly(
        name="fault",
        experiment=Experiment(step=H, t_end=N * H, ordering="jacobi"),
        components=(Component("s", fmus["source"].name),
                    Component("f", fmus["fault"].name, parameters={"fail_at": 0.3})),
        connections=(Connection("s", "f", (("y", "u"),)),),
        fmu_dir=fmus["source"].parent,
    )
    with pytest.raises(SimulationError, match="returned Discard at t = 0.30000000000000004 s"):
        run(asm)
