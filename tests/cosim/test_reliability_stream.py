"""The record streams in chunks (docs/cosim.md, Streaming): chunk boundaries change
nothing, the CSV stream writes what write_csv writes, a record too large is refused; a
run stops at a step boundary on its flag (docs/cosim.md, Interruptions)."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "fmu_src"))

import qf_test_build  # noqa: E402

from orchestrator import signals  # noqa: E402
from orchestrator.cosim import master  # noqa: E402
from orchestrator.cosim.observers import record_buffer  # noqa: E402
from orchestrator.cosim.record import CSVStream, read_csv, write_csv  # noqa: E402
from orchestrator.cosim.system.errors import AssemblyError  # noqa: E402
from orchestrator.cosim.system.model import (  # noqa: E402
    Assembly,
    Component,
    Connection,
    Experiment,
)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return qf_test_build.build_test_fmus(tmp_path_factory.mktemp("stream_fmus"))


def _chain(fmus, t_end=0.05):
    folder = fmus["source"].parent
    return Assembly(
        name="chain", fmu_dir=folder,
        experiment=Experiment(step=0.001, t_end=t_end, ordering="gauss-seidel",
                              order=("s", "c1", "p")),
        components=(Component("s", fmus["source"].name, parameters={"y0": 1.0}),
                    Component("c1", fmus["gain"].name, parameters={"k": 2}),
                    Component("p", fmus["latch"].name)),
        connections=(Connection("s", "c1", (("y", "u"),)),
                     Connection("c1", "p", (("y", "a"),))),
    )


def test_chunk_boundaries_change_nothing(fmus, monkeypatch, tmp_path):
    checked = master.prepare(_chain(fmus), master.RunOptions())
    whole = master.execute(checked).record
    monkeypatch.setattr(record_buffer, "CHUNK_ROWS", 7)
    chunks = []
    outcome = master.execute(checked, sink=chunks.append)
    assert len(chunks) > 5 and max(len(c) for c in chunks) <= 7
    for rec in (outcome.record, np.concatenate(chunks)):
        assert rec.dtype == whole.dtype
        for name in whole.dtype.names:
            np.testing.assert_array_equal(rec[name], whole[name])
    path = tmp_path / "s.csv"
    with CSVStream(path, whole.dtype.names) as stream:
        for chunk in chunks:
            stream.write(chunk)
    write_csv(whole, tmp_path / "w.csv")
    assert path.read_bytes() == (tmp_path / "w.csv").read_bytes()
    assert len(read_csv(path)) == len(whole)


def test_keep_false_holds_nothing(fmus):
    checked = master.prepare(_chain(fmus), master.RunOptions())
    chunks = []
    outcome = master.execute(checked, sink=chunks.append, keep=False)
    assert len(outcome.record) == 0 and outcome.rows == sum(map(len, chunks)) == 51


def test_stop_flag_stops_at_the_next_step(fmus):
    checked = master.prepare(_chain(fmus), master.RunOptions())
    flag = master.StopFlag()
    flag.signal = 2
    outcome = master.execute(checked, stop=flag)
    assert outcome.interrupted == 2 and outcome.ended_at == 0.0 and len(outcome.record) == 1


def test_a_10_gb_record_is_refused_before_instantiation(fmus, tmp_path, monkeypatch):
    checked = master.prepare(_chain(fmus, t_end=1e8), master.RunOptions())
    assert master.record_bytes(checked) > 10 * 2**30
    monkeypatch.setattr(master.FMUInstance, "instantiate",
                        lambda self: pytest.fail("instantiated"))
    with pytest.raises(AssemblyError, match=r"GiB in memory, more than"):
        master.execute(checked)
    with pytest.raises(AssemblyError, match=r"GiB of result.csv, more than the .* free"):
        master.check_record_fits(checked, tmp_path, keep=False)


def test_interrupt_on_signals_inside_a_run_stops_at_a_step_boundary(fmus, monkeypatch):
    """A signal while a step loop that reads the host's flag runs (raised here from the
    sink, in the main thread between two chunks) only sets that flag: the loop stops at
    its next step, the instances are freed, and run() raises Interrupted with the rows
    recorded; no FMU status is involved. Outside a run the same handler raises at once.
    A run given no flag is not stopped by it: the library keeps no process-wide flag."""
    monkeypatch.setattr(record_buffer, "CHUNK_ROWS", 7)
    checked = master.prepare(_chain(fmus), master.RunOptions())
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    sent = []

    def sink(chunk):
        if not sent:
            sent.append(len(chunk))
            signal.raise_signal(signal.SIGTERM)

    with signals.interrupt_on_signals() as flag:
        outcome = master.execute(checked, sink=sink, stop=flag)
        assert flag.signal == signal.SIGTERM and outcome.interrupted == signal.SIGTERM
        assert 7 <= len(outcome.record) < 51 and outcome.ended_at < 0.05
        assert flag.main_loops == 0  # execute left the flag
        with pytest.raises(master.Interrupted, match=r"interrupted \(SIGTERM\) at t = 0.0 s") \
                as caught:
            master.run(_chain(fmus), stop=flag)  # still set: stops before the first step
        assert caught.value.signal == signal.SIGTERM and len(caught.value.result) == 1
        whole = master.execute(checked)  # no flag given: nothing stops it
        assert whole.interrupted == 0 and len(whole.record) == checked.n_steps + 1
    with signals.interrupt_on_signals(), pytest.raises(master.Interrupted) as now:
        signal.raise_signal(signal.SIGINT)
    assert now.value.signal == signal.SIGINT and now.value.time is None
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
