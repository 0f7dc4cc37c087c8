"""The master's timing, record, errors and speed-relevant behaviour (docs/timing.md).

Small pythonfmu FMUs with known answers (``fmu_src/``; they import no quadfmu package,
so they run in the pytest process):

* source ``s``: ``y`` after doStep(t_k) is ``y0 + (k+1)*rate`` (value at t_{k+1});
* gains ``c1``, ``c2`` ("controllers"): ``y = k*u`` and ``z = v``, interval outputs
  (commands held on [t_k, t_{k+1})), ``y0`` after initialisation;
* latch ``p`` ("plant"): ``xa``, ``xb`` after the step are the inputs ``a``, ``b`` it
  was given (values at t_{k+1}); ``a_act`` (interval) is the ``a`` applied;
* fault ``f``, ``g``: a pass-through that fails on purpose (Discard, an exception in
  doStep, a getter or exitInitializationMode, a refused parameter, a NaN output) and
  refuses a non-finite input, for the master's failure paths. The ``fmi_calls`` spy
  records every FMI call the master makes on each instance.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "fmu_src"))

import qf_test_build  # noqa: E402

from orchestrator.cosim import instance as fmu_module  # noqa: E402
from orchestrator.cosim import registry  # noqa: E402
from orchestrator.cosim.description import pythonfmu  # noqa: E402
from orchestrator.cosim.master import (  # noqa: E402
    RunOptions,
    SimulationError,
    prepare,
    record_dtype,
    run,
    simulate,
)
from orchestrator.cosim.record import read_csv, write_csv  # noqa: E402
from orchestrator.cosim.system.errors import AssemblyError  # noqa: E402
from orchestrator.cosim.system.model import (  # noqa: E402
    Assembly,
    Component,
    Connection,
    Experiment,
)
from orchestrator.cosim.system.toml_reader import read_toml as load_assembly  # noqa: E402
from orchestrator.cosim.system.toml_writer import write_assembly  # noqa: E402

NAN = float("nan")


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """The test FMUs, built once (with the Timing vendor annotation)."""
    return qf_test_build.build_test_fmus(tmp_path_factory.mktemp("test_fmus"))


def chain(
    fmus: dict[str, Path],
    ordering: str = "gauss-seidel",
    n: int = 8,
    h: float = 0.1,
    t0: float = 0.0,
) -> Assembly:
    """s -> c1 -> c2 -> p, c1 -> p, p.xa -> c1.v (feedback from the plant)."""
    folder = fmus["source"].parent
    return Assembly(
        name="chain",
        experiment=Experiment(
            step=h, t_end=t0 + n * h, t_start=t0, ordering=ordering,
            order=("c1", "c2", "p", "s"),
        ),
        components=(
            Component("s", fmus["source"].name, role="trajectory", parameters={"y0": 10.0}),
            Component("c1", fmus["gain"].name, role="position", parameters={"k": 2, "y0": -5}),
            Component("c2", fmus["gain"].name, role="attitude", parameters={"k": 3, "y0": -7}),
            Component("p", fmus["latch"].name, role="plant", parameters={"x0": -1.0}),
        ),
        connections=(
            Connection("s", "c1", (("y", "u"),)),
            Connection("c1", "c2", (("y", "u"),)),
            Connection("c1", "p", (("y", "a"),)),
            Connection("c2", "p", (("y", "b"),)),
            Connection("p", "c1", (("xa", "v"),)),
        ),
        fmu_dir=folder,
    )


def col(result: np.ndarray, name: str) -> list[float]:
    return result[name].tolist()


def assert_same(actual, expected) -> None:
    np.testing.assert_array_equal(np.asarray(actual, float), np.asarray(expected, float))


# ---------------------------------------------------------------------------------------
# Timing
# ---------------------------------------------------------------------------------------


def test_gauss_seidel_every_block_reads_values_at_t_k(fmus):
    n = 8
    r = run(chain(fmus, "gauss-seidel", n))
    assert r.dtype.names[0] == "time"
    assert len(r) == n + 1
    ks = range(n)
    # source: value at t_k in row k (row N too)
    assert_same(r["s.y"], [10 + k for k in range(n + 1)])
    # controllers: commands from values at t_k, interval outputs read after step k
    assert_same(r["c1.y"][:n], [2 * (10 + k) for k in ks])
    assert_same(r["c2.y"][:n], [6 * (10 + k) for k in ks])  # sees c1's update of step k
    # plant: applies this step's commands; its state at t_k in row k
    assert_same(r["p.a_act"][:n], [2 * (10 + k) for k in ks])
    assert_same(r["p.xa"], [-1.0] + [2 * (10 + k - 1) for k in range(1, n + 1)])
    assert_same(r["p.xb"], [-1.0] + [6 * (10 + k - 1) for k in range(1, n + 1)])
    # feedback from the plant: no delay (c1 reads the plant's state at t_k)
    assert_same(r["c1.z"][:n], r["p.xa"][:n])
    # last row: final instants, NaN interval columns
    for name in ("c1.y", "c1.z", "c2.y", "c2.z", "p.a_act"):
        assert math.isnan(r[name][-1]), name
        assert not np.isnan(r[name][:n]).any(), name
    assert r["p.xa"][-1] == 2 * (10 + n - 1)


def test_jacobi_delays_one_step_per_controller_hop(fmus):
    n = 8
    r = run(chain(fmus, "jacobi", n))
    ks = range(n)
    assert_same(r["s.y"], [10 + k for k in range(n + 1)])
    # out of the source: no delay
    assert_same(r["c1.y"][:n], [2 * (10 + k) for k in ks])
    # out of controller c1: one step (step 0 uses c1's t0 command y0 = -5)
    assert_same(r["c2.y"][:n], [3 * -5] + [6 * (10 + k - 1) for k in range(1, n)])
    # the plant applies in step k: a (one hop) from t_{k-1} data, b (two hops) from t_{k-2}
    assert_same(r["p.a_act"][:n], [-5] + [2 * (10 + k - 1) for k in range(1, n)])
    b_applied = [-7, 3 * -5] + [6 * (10 + j - 2) for j in range(2, n)]  # in step j
    assert_same(r["p.xb"], [-1.0] + b_applied)  # row k: state at t_k, b of step k-1
    assert_same(r["p.xa"], [-1.0, -5] + [2 * (10 + k - 2) for k in range(2, n + 1)])
    # out of the plant: no delay
    assert_same(r["c1.z"][:n], r["p.xa"][:n])
    for name in ("c1.y", "c2.y", "p.a_act"):
        assert math.isnan(r[name][-1])


def assert_records_equal(a, b):
    """Two records equal column by column, bit for bit, NaN equal to NaN."""
    assert a.dtype.names == b.dtype.names
    for name in a.dtype.names:
        x, y = a[name], b[name]
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), name
        else:
            assert np.array_equal(x, y), name


def test_step_zero_applies_t0_outputs_and_single_initial_transfer(fmus):
    r = run(chain(fmus, "jacobi", 4))
    # in step 0 the plant applies the controllers' t0 commands (their y0 parameters)
    assert r["p.a_act"][0] == -5.0
    assert r["p.xb"][1] == -7.0
    # n_set_a: the inputs are set once in initialisation mode (libcosim's order, see
    # docs/cosim.md), once more after initialisation is left (row 0), then once per step:
    # k + 2 in row k >= 1
    assert_same(r["p.n_set_a"], [1, 3, 4, 5, 6])
    r = run(chain(fmus, "gauss-seidel", 4))
    assert_same(r["p.n_set_a"], [1, 3, 4, 5, 6])


def test_time_is_on_the_integer_grid(fmus):
    n, h, t0 = 1000, 0.1, 0.5
    asm = chain(fmus, "gauss-seidel", n, h, t0).with_record(
        ["s.t_last", "s.dt_last", "s.y"]
    )
    r = run(asm)
    expected = [t0 + k * h for k in range(n + 1)]  # one product and one sum per point
    assert r["time"].tolist() == expected
    assert r["time"][-1] == t0 + n * h
    # accumulating floats would drift off the grid: make sure the test can tell
    acc, accumulated = t0, [t0]
    for _ in range(n):
        acc += h
        accumulated.append(acc)
    assert accumulated != expected
    # the FMUs got exactly t_k and h in doStep(t_k, h): t_last after step k is t_k
    assert r["s.t_last"][1:].tolist() == expected[:-1]
    assert set(r["s.dt_last"][1:].tolist()) == {h}


def test_dt_is_a_deprecated_alias_of_step(fmus):
    """``dt=`` still works on RunOptions and run, with a DeprecationWarning; the record is
    the one ``step=`` gives; both given and different is refused."""
    from orchestrator.cosim.master import RunOptions

    asm = chain(fmus, n=4, h=0.1)
    with pytest.warns(DeprecationWarning, match=r"RunOptions\(dt=\.\.\.\) is deprecated"):
        options = RunOptions(t_end=0.3, dt=0.05)
    assert options.step == 0.05
    with pytest.warns(DeprecationWarning, match=r"RunOptions\.dt is deprecated"):
        assert options.dt == 0.05
    with pytest.warns(DeprecationWarning, match=r"run\(dt=\.\.\.\) is deprecated"):
        old = run(asm, t_end=0.3, dt=0.05)
    new = run(asm, t_end=0.3, step=0.05)
    assert len(new) == 7 and old.tobytes() == new.tobytes()
    with pytest.raises(TypeError, match="step=0.1 and its deprecated alias dt=0.05 differ"), \
            pytest.warns(DeprecationWarning):
        RunOptions(step=0.1, dt=0.05)


def test_t_end_must_be_a_multiple_of_the_step(fmus):
    asm = chain(fmus)
    with pytest.raises(AssemblyError, match="not a positive integer multiple"):
        run(asm, t_end=0.85)
    with pytest.raises(AssemblyError, match="not a positive integer multiple"):
        run(asm, t_end=0.0)
    r = run(asm, t_end=0.3, step=0.1)  # 0.3/0.1 = 2.9999999999999996: within 1e-9
    assert len(r) == 4 and r["time"][-1] == 3 * 0.1


def test_multi_rate_source_steps_every_n_with_n_h(fmus):
    n, h = 10, 0.1
    asm = Assembly(
        name="mr",
        experiment=Experiment(step=h, t_end=n * h, ordering="gauss-seidel", order=("c", "s")),
        components=(
            Component("s", fmus["source"].name, every=2, parameters={"rate": 2}),
            Component("c", fmus["gain"].name),
        ),
        connections=(Connection("s", "c", (("y", "u"),)),),
        record=("s.*", "c.y", "c.n_steps"),
        fmu_dir=fmus["source"].parent,
    )
    r = run(asm)
    # s steps at k = 0, 2, 4, ... with step 2h, at t_k
    assert r["s.n_steps"][-1] == n / 2
    assert r["c.n_steps"][-1] == n
    assert set(r["s.dt_last"][1:].tolist()) == {2 * h}
    assert r["s.t_last"].tolist() == [-1.0] + [(k - 1 - (k - 1) % 2) * h for k in range(1, n + 1)]
    # its output (value at t_{k+2} after the step at k) changes at its steps and holds
    assert_same(r["s.y"], [0] + [k + 1 if k % 2 else k for k in range(1, n + 1)])
    assert_same(r["c.y"][:n], r["s.y"][:n])  # c steps first in the order: reads row k
    with pytest.raises(AssemblyError, match="every = 2"):
        run(asm, t_end=0.9)


def test_multi_rate_controller_holds_its_interval_outputs(fmus):
    n, h = 8, 0.1
    asm = Assembly(
        name="mr2",
        experiment=Experiment(step=h, t_end=n * h, ordering="gauss-seidel",
                              order=("c", "p", "s")),
        components=(
            Component("s", fmus["source"].name),
            Component("c", fmus["gain"].name, every=2, parameters={"k": 2.0}),
            Component("p", fmus["latch"].name),
        ),
        connections=(
            Connection("s", "c", (("y", "u"),)),
            Connection("c", "p", (("y", "a"),)),
        ),
        fmu_dir=fmus["source"].parent,
    )
    r = run(asm)
    held = [2 * (k - k % 2) for k in range(n)]  # computed from s(t_k) at even k, held
    assert_same(r["c.y"][:n], held)
    assert_same(r["p.a_act"][:n], held)
    assert math.isnan(r["c.y"][-1])
    assert r["c.n_steps"][-1] == n / 2


# ---------------------------------------------------------------------------------------
# Parameters, record selection, files
# ---------------------------------------------------------------------------------------


def test_parameters_are_applied_and_overridable(fmus):
    asm = chain(fmus, n=3)
    r = run(asm, params={"s.rate": 3, "s.y0": 1.5, "c1.k": 0.5})
    assert_same(r["s.y"], [1.5, 4.5, 7.5, 10.5])  # Integer rate, Real y0
    assert_same(r["c1.y"][:3], [0.75, 2.25, 3.75])
    with pytest.raises(AssemblyError, match="non-integer"):
        run(asm, params={"s.rate": 1.5})


def test_record_selection_and_order(fmus):
    r = run(chain(fmus, n=2), record=["p.*", "c1.y"])
    assert r.dtype.names == (
        "time", "p.xa", "p.xb", "p.acc", "p.a_act", "p.n_set_a", "c1.y",
    )
    default = run(chain(fmus, n=2))
    assert default.dtype.names[1:6] == ("s.y", "s.t_last", "s.dt_last", "s.n_steps", "s.count")
    assert default.dtype["s.count"] == np.int32  # every type is recorded, in its own type


def test_run_from_file_and_csv_round_trip(fmus, tmp_path):
    path = write_assembly(chain(fmus, n=5), tmp_path / "chain.toml")
    r = run(path)
    again = run(load_assembly(path))
    assert_records_equal(r, again)
    csv = write_csv(r, tmp_path / "r.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chain.toml", "r.csv"]  # no temp
    back = read_csv(csv)  # a CSV of numbers reads back as float64 columns
    assert back.dtype.names == r.dtype.names
    assert all(back.dtype[n] == np.float64 for n in back.dtype.names)
    assert_records_equal(back, r.astype(back.dtype))  # the Integer s.count exactly too
    last = csv.read_text().splitlines()[-1].split(",")
    names = r.dtype.names
    assert last[names.index("p.a_act")] == "" and last[names.index("p.xa")] != ""


def test_progress_bar_goes_to_stderr(fmus, capsys):
    run(chain(fmus, n=2500), progress=True)
    captured = capsys.readouterr()
    assert "2500" in captured.err and captured.out == ""


# ---------------------------------------------------------------------------------------
# Errors before instantiation
# ---------------------------------------------------------------------------------------


@pytest.fixture
def no_instantiation(monkeypatch):
    """Make any instantiation fail loudly: checks must fire first."""

    def refuse(self):
        raise AssertionError(f"{self.name} was instantiated")

    monkeypatch.setattr(fmu_module.FMUInstance, "instantiate", refuse)


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        (
            lambda a: a.with_parameters({"p.x00": 1.0}),
            r"component 'p' \(QfTestLatch.fmu\): no parameter 'x00'; did you mean 'x0'\?",
        ),
        (
            lambda a: a.with_record(["p.xaa"]),
            r"component 'p' has no output 'xaa'; did you mean 'xa'\?",
        ),
        (
            lambda a: a.with_record(["pp.xa"]),
            r"no component 'pp'; did you mean 'p'\?",
        ),
        (
            lambda a: a.with_experiment(order=("c1", "c2", "p")),
            r"order: missing s",
        ),
        (
            lambda a: a.with_experiment(ordering="gaus-seidel"),
            r"did you mean 'gauss-seidel'\?",
        ),
    ],
)
def test_misspellings_fail_before_instantiation(fmus, no_instantiation, change, pattern):
    with pytest.raises(AssemblyError, match=pattern):
        run(change(chain(fmus)))


def _with_connection(asm: Assembly, conn: Connection) -> Assembly:
    return dataclasses.replace(asm, connections=(*asm.connections, conn))


@pytest.mark.parametrize(
    ("conn", "pattern"),
    [
        (Connection("s", "c2", (("yy", "v"),)), r"'s' \(QfTestSource.fmu\) has no output 'yy'"
                                                 r"; did you mean 'y'\?"),
        (Connection("s", "c2", (("y", "vv"),)), r"'c2' \(QfTestGain.fmu\) has no input 'vv'"
                                                 r"; did you mean 'v'\?"),
        (Connection("s", "cc2", (("y", "v"),)), r"no component 'cc2'; did you mean 'c2'\?"),
        (Connection("s", "p", (("y", "xa"),)), r"p\.xa is an output, not an input"),
        (Connection("s", "p", (("y", "a"),)), r"input p\.a is connected twice: from c1\.y "
                                               r"and from s\.y"),
        (Connection("s", "c2", (("count", "v"),)), r"type mismatch: s\.count is Integer, "
                                                    r"c2\.v is Real"),
    ],
)
def test_bad_connections_fail_before_instantiation(fmus, no_instantiation, conn, pattern):
    with pytest.raises(AssemblyError, match=pattern):
        run(_with_connection(chain(fmus), conn))


def test_misspelt_component_in_file_fails_before_instantiation(fmus, tmp_path,
                                                                no_instantiation):
    path = write_assembly(chain(fmus), tmp_path / "a.toml")
    text = path.read_text().replace('from = "c1"\nto = "c2"', 'from = "c11"\nto = "c2"')
    path.write_text(text)
    with pytest.raises(AssemblyError, match=r"no component 'c11'; did you mean 'c1'\?"):
        run(path)
    with pytest.raises(AssemblyError, match=r"did you mean 'c1'\?"):
        load_assembly(path)


def test_missing_fmu_file_is_reported(fmus, no_instantiation):
    asm = chain(fmus)
    comps = tuple(
        dataclasses.replace(c, fmu="QfTestLach.fmu") if c.name == "p" else c
        for c in asm.components
    )
    with pytest.raises(AssemblyError, match=r"'p': FMU file not found.*did you mean "
                                            r"'QfTestLatch.fmu'\?"):
        run(dataclasses.replace(asm, components=comps))


# ---------------------------------------------------------------------------------------
# Errors while running
# ---------------------------------------------------------------------------------------


class _SpyLibrary:
    """Forwards every attribute of an FMU's ctypes library; records each ``fmi2*`` call
    as ``(function, first argument, status)`` (the first argument is the instance
    handle, or the instance name for fmi2Instantiate) and can replace the status an
    FMI function returned (:meth:`FMICalls.fake`)."""

    def __init__(self, dll, log: list, fakes: dict):
        self._dll, self._log, self._fakes = dll, log, fakes

    def __getattr__(self, name):
        attr = getattr(self._dll, name)
        if not name.startswith("fmi2"):
            return attr

        def call(*args):
            status = attr(*args)
            fake = self._fakes.get(name)
            if fake is not None and fake[1](*args):
                status = fake[0]
            self._log.append((name, status))
            return status

        return call


class FMICalls:
    """The FMI calls the master made on each instance: ``calls[name] = [(function,
    status), ...]`` from fmi2Instantiate on, in order."""

    def __init__(self):
        self.calls: dict[str, list] = {}
        self._fakes: dict[str, dict] = {}

    def fake(self, component: str, function: str, status: int, when) -> None:
        """Make ``function`` of ``component`` return ``status`` (after the real call) when
        ``when(*args)`` is true."""
        self._fakes.setdefault(component, {})[function] = (status, when)

    def after(self, component: str, function: str) -> list[str]:
        """The functions called on ``component`` after its last call of ``function``."""
        names = [c[0] for c in self.calls[component]]
        last = len(names) - 1 - names[::-1].index(function)
        return names[last + 1:]


@pytest.fixture
def fmi_calls(monkeypatch) -> FMICalls:
    """Watch every FMI call of the master (a spy on the real libraries: each call and
    its status reach the real FMU and come back unchanged unless faked).

    The master binds fmi2SetReal/fmi2DoStep/fmi2GetReal for its step loop right after
    fmi2Instantiate; those bindings are replaced by the spy's too."""
    spy = FMICalls()
    original = fmu_module.FMUInstance.instantiate

    def instantiate(self):
        original(self)
        log = spy.calls.setdefault(self.name, [("fmi2Instantiate", None)])
        lib = _SpyLibrary(self._slave.dll, log, spy._fakes.setdefault(self.name, {}))
        self._slave.dll = lib
        self.set_real, self.get_real = lib.fmi2SetReal, lib.fmi2GetReal
        self.do_step_raw = lib.fmi2DoStep

    monkeypatch.setattr(fmu_module.FMUInstance, "instantiate", instantiate)
    return spy


def faulty(fmus: dict[str, Path], n: int = 10, h: float = 0.1,
           ordering: str = "gauss-seidel") -> Assembly:
    """s -> f -> g, all instant outputs, stepped in the order g, f, s: each block reads
    what the one before it had after the previous step (so a NaN that f produces in
    step k reaches the record at row k+1 and g in step k+1)."""
    return Assembly(
        name="faulty",
        experiment=Experiment(step=h, t_end=n * h, ordering=ordering, order=("g", "f", "s")),
        components=(
            Component("s", fmus["source"].name),
            Component("f", fmus["fault"].name),
            Component("g", fmus["fault"].name),
        ),
        connections=(Connection("s", "f", (("y", "u"),)), Connection("f", "g", (("y", "u"),))),
        fmu_dir=fmus["source"].parent,
    )


def assert_released(spy: FMICalls, failed: str, call: str, status: int, initialised=True):
    """After ``failed``'s ``call`` returned ``status``: the failing instance got what FMI
    2.0 allows after that status (Fatal: nothing, Error: free only, else terminate and
    free), every other instance was terminated (once initialised) and freed."""
    assert spy.calls[failed][-1 if status == 4 else -2 if status == 3 else -3] == (call,
                                                                                  status)
    expected = {4: [], 3: ["fmi2FreeInstance"]}.get(status,
                                                    ["fmi2Terminate", "fmi2FreeInstance"])
    assert spy.after(failed, call) == expected, spy.calls[failed][-4:]
    for name, calls in spy.calls.items():
        if name != failed:
            tail = [c[0] for c in calls[-2:]]
            if initialised:
                assert tail == ["fmi2Terminate", "fmi2FreeInstance"], (name, calls[-4:])
                assert calls[-2][1] == 0, (name, calls[-2])
            else:
                assert tail[-1] == "fmi2FreeInstance", (name, calls[-4:])
                assert "fmi2Terminate" not in [c[0] for c in calls], (name, calls)
    assert not registry.LOG_SINKS  # every instance let go of its logger


@pytest.mark.parametrize(("mode", "status"), [(0, "Discard"), (1, "Fatal")])
def test_failing_do_step_raises_with_reason_and_partial_result(fmus, fmi_calls, mode, status):
    h = 0.1
    asm = chain(fmus, "gauss-seidel", n=10, h=h)
    with pytest.raises(SimulationError) as info:
        run(asm, params={"s.fail_at": 0.5, "s.fail_mode": mode})
    err = info.value
    t5 = 5 * h
    assert err.component == "s" and err.call == "fmi2DoStep" and err.time == t5
    message = str(err)
    assert message.startswith(f"component 's': fmi2DoStep returned {status} at t = {t5!r} s: ")
    assert "source refuses to step at t=0.5" in err.reason
    if mode == 1:
        assert "RuntimeError" in message
    # rows 0..5: row 5 (t_5) holds the values at t_5, its interval columns NaN
    result = err.result
    assert len(result) == 6
    assert result["time"].tolist() == [k * h for k in range(6)]
    assert_same(result["s.y"], [10 + k for k in range(6)])
    assert_same(result["c1.y"][:5], [2 * (10 + k) for k in range(5)])
    assert math.isnan(result["c1.y"][5])
    assert_released(fmi_calls, "s", "fmi2DoStep", {"Discard": 2, "Fatal": 4}[status])
    # in step 5, c1, c2 and p (before s in the order) stepped; s failed: 6 doSteps each
    # for c1, c2, p and 6 calls (5 OK, the failing one) for s
    for name in ("c1", "c2", "p", "s"):
        assert [c[0] for c in fmi_calls.calls[name]].count("fmi2DoStep") == 6, name
    assert len(run(asm)) == 11  # a new run works


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_discard_names_component_call_time_and_logged_reason(fmus, fmi_calls, ordering):
    h = 0.1
    with pytest.raises(SimulationError) as info:
        run(faulty(fmus, h=h, ordering=ordering), params={"f.fail_at": 0.3, "f.mode": 0})
    err = info.value
    t3 = 3 * h
    assert (err.component, err.call, err.time) == ("f", "fmi2DoStep", t3)
    assert err.reason == f"[Error] fault (f): refuses to step at t={t3!r}", err.reason
    assert str(err) == f"component 'f': fmi2DoStep returned Discard at t = {t3!r} s: " \
                       f"{err.reason}"
    assert err.result["time"].tolist() == [k * h for k in range(4)]
    assert_same(err.result["s.y"], [0, 1, 2, 3])
    assert_same(err.result["f.n_steps"], [0, 1, 2, 3])
    assert_released(fmi_calls, "f", "fmi2DoStep", 2)


def test_nan_output_stops_the_run_at_the_consumer_that_refuses_it(fmus, fmi_calls):
    """f's output turns NaN after its step at t_5 (f itself returns OK); g refuses the
    NaN input in the next step: the error names g, its doStep at t_6 and g's reason,
    and the record keeps the NaN it was given (row 6)."""
    h = 0.1
    with pytest.raises(SimulationError) as info:
        run(faulty(fmus, h=h), params={"f.fail_at": 0.5, "f.mode": 2})
    err = info.value
    t6 = 6 * h
    assert (err.component, err.call, err.time) == ("g", "fmi2DoStep", t6)
    assert err.reason == f"[Error] fault (g): t={t6!r}: input u is not finite (nan)"
    assert f"component 'g': fmi2DoStep returned Discard at t = {t6!r} s" in str(err)
    result = err.result
    assert len(result) == 7
    assert_same(result["f.y"][:6], [0, 0, 1, 2, 3, 4])  # f passes s's value on
    assert math.isnan(result["f.y"][6])
    assert_same(result["g.y"], [0, 0, 0, 1, 2, 3, 4])
    assert [c for c in fmi_calls.calls["f"] if c[0] == "fmi2DoStep" and c[1]] == []
    assert_released(fmi_calls, "g", "fmi2DoStep", 2)


def test_exception_in_do_step_is_fatal_and_the_instance_is_left_alone(fmus, fmi_calls):
    h = 0.1
    with pytest.raises(SimulationError) as info:
        run(faulty(fmus, h=h), params={"f.fail_at": 0.2, "f.mode": 1})
    err = info.value
    t2 = 2 * h
    assert (err.component, err.call, err.time) == ("f", "fmi2DoStep", t2)
    assert str(err).startswith(f"component 'f': fmi2DoStep returned Fatal at t = {t2!r} s: ")
    assert "RuntimeError" in err.reason and f"fault (f): do_step raises at t={t2!r}" in \
        err.reason, err.reason
    assert len(err.result) == 3
    assert_released(fmi_calls, "f", "fmi2DoStep", 4)


def test_exception_in_a_getter_is_fatal_in_get_real(fmus, fmi_calls):
    h = 0.1
    with pytest.raises(SimulationError) as info:
        run(faulty(fmus, h=h), params={"f.fail_at": 0.4, "f.mode": 3})
    err = info.value
    t4 = 4 * h
    assert (err.component, err.call, err.time) == ("f", "fmi2GetReal", t4)
    assert "returned Fatal" in str(err)
    assert "fault (f): y cannot be read after the failing step" in err.reason, err.reason
    assert len(err.result) == 5
    assert_released(fmi_calls, "f", "fmi2GetReal", 4)


def test_exception_in_exit_initialization_mode_is_fatal(fmus, fmi_calls):
    with pytest.raises(SimulationError) as info:
        run(faulty(fmus), params={"f.mode": 4})
    err = info.value
    assert (err.component, err.call, err.time) == ("f", "fmi2ExitInitializationMode", 0.0)
    assert str(err).startswith("component 'f': fmi2ExitInitializationMode returned Fatal "
                               "at t = 0.0 s: ")
    assert "fault (f): exit_initialization_mode raises" in err.reason, err.reason
    assert len(err.result) == 0 and err.result.dtype.names[0] == "time"
    assert_released(fmi_calls, "f", "fmi2ExitInitializationMode", 4)
    assert "fmi2DoStep" not in [c[0] for calls in fmi_calls.calls.values() for c in calls]


def test_failure_in_initialisation_names_the_variable(fmus, fmi_calls):
    """A parameter the FMU refuses (its setter raises): Fatal from fmi2SetReal, naming
    the variable, before any instance entered initialisation."""
    with pytest.raises(SimulationError) as info:
        run(faulty(fmus), params={"f.limit": -1.0})
    err = info.value
    assert (err.component, err.call, err.variable, err.time) == ("f", "fmi2SetReal", "limit",
                                                                 0.0)
    assert str(err).startswith("component 'f': fmi2SetReal (variable 'limit') returned Fatal "
                               "at t = 0.0 s: ")
    assert "fault (f): limit=-1.0 must be >= 0" in err.reason, err.reason
    assert len(err.result) == 0
    assert_released(fmi_calls, "f", "fmi2SetReal", 4, initialised=False)


# pythonfmu 0.7.0 turns every Python exception into fmi2Fatal and a False from do_step
# into fmi2Discard: no pythonfmu FMU returns fmi2Error or fmi2Warning from a call the
# master makes, so these two statuses are faked on top of the real calls.
@pytest.mark.parametrize(("code", "status", "tail"), [
    (3, "Error", ["fmi2FreeInstance"]),
])
def test_error_stops_the_run(fmus, fmi_calls, code, status, tail):
    h = 0.1
    t3 = 3 * h
    fmi_calls.fake("f", "fmi2DoStep", code, lambda _c, t, *_: t >= t3 - 1e-12)
    with pytest.raises(SimulationError) as info:
        run(faulty(fmus, h=h))
    err = info.value
    assert (err.component, err.call, err.time) == ("f", "fmi2DoStep", t3)
    assert str(err) == (f"component 'f': fmi2DoStep returned {status} at t = {t3!r} s "
                        "(the FMU logged no reason)")
    assert len(err.result) == 4
    assert fmi_calls.after("f", "fmi2DoStep") == tail
    assert_released(fmi_calls, "f", "fmi2DoStep", code)


def test_simulate_keeps_the_rows_of_a_failed_run(fmus):
    """The same failure through ``simulate`` on a prepared assembly."""
    checked = prepare(faulty(fmus, n=20, h=0.05), RunOptions(params={"f.fail_at": 0.5}))
    with pytest.raises(SimulationError) as info:
        simulate(checked)
    err = info.value
    assert (err.component, err.call, err.time) == ("f", "fmi2DoStep", 10 * 0.05)
    assert err.result.dtype == record_dtype(checked)
    assert len(err.result) == 11
    assert_same(err.result["s.y"], range(11))


def test_process_exits_cleanly_after_fatal_errors(fmus):
    """After fmi2Fatal the instance is left alone (pythonfmu 0.7.0 has already released
    its Python objects; freeing it again corrupted memory and crashed a later garbage
    collection): runs, garbage collections and the interpreter's exit stay clean."""
    script = textwrap.dedent(
        f"""
        import gc, sys
        sys.path.insert(0, {str(Path(__file__).resolve().parent)!r})
        sys.path.insert(0, {str(Path(__file__).resolve().parent / "fmu_src")!r})
        import qf_test_build
        from test_master import chain
        from orchestrator.cosim.master import SimulationError, run
        fmus = qf_test_build.build_test_fmus()
        asm = chain(fmus, n=10)
        for mode in (1, 0, 1, 1, 0, 1):
            try:
                run(asm, params={{"s.fail_at": 0.5, "s.fail_mode": mode}})
            except SimulationError:
                pass
            gc.collect()
            assert len(run(asm)) == 11
            gc.collect()
        print("clean")
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "clean"


def test_start_time_offsets_the_grid(fmus):
    r = run(chain(fmus, n=4, h=0.25, t0=10.0))
    assert r["time"].tolist() == [10.0, 10.25, 10.5, 10.75, 11.0]
    assert r["s.t_last"][1:].tolist() == [10.0, 10.25, 10.5, 10.75]


def test_python_level_failure_becomes_simulation_error(fmus, monkeypatch):
    # A failure in the master's own Python code (here while reading outputs) is not
    # something an FMU can cause, so it is made by patching FMUInstance.get_outputs.
    original = fmu_module.FMUInstance.get_outputs

    def broken(self, time=None):
        if self.name == "p":
            raise ValueError("boom")
        return original(self, time)

    monkeypatch.setattr(fmu_module.FMUInstance, "get_outputs", broken)
    with pytest.raises(SimulationError) as info:
        run(chain(fmus, n=2))
    err = info.value
    assert err.component == "p" and err.time == 0.0 and "ValueError: boom" in str(err)
    assert len(err.result) == 0 and err.result.dtype.names[0] == "time"
    assert not registry.LOG_SINKS


def test_exit_hook_for_pythonfmu_state_is_harmless_mid_process(fmus):
    """The atexit hook that releases pythonfmu's interpreter state in order (see
    orchestrator.cosim.description.pythonfmu) may run while libraries stay loaded: later
    runs still work."""
    first = run(chain(fmus, n=3))
    assert any("QfTestSource" in p for p in registry.PYTHONFMU_LIBRARIES)
    pythonfmu.release_pythonfmu_states()
    again = run(chain(fmus, n=3))
    assert_records_equal(first, again)
