"""Issue 11, point 1: every FMI type in connections, start values, records, CSV, SSP
and ``quadfmu info``.

``QfT11Types`` (fmu_src/qf_t11_types.py) has a parameter, an input and an output of each
of Real, Integer, Boolean, String and Enumeration; two of them are chained a -> b on all
five ports.
"""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.cosim.info import describe
from orchestrator.cosim.master import run
from orchestrator.cosim.record import read_csv, write_csv
from orchestrator.cosim.system.checks import check_assembly
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.model import Assembly, Component, Connection, Experiment
from tests.cosim.t11_common import t11_fmus

PORTS = ("real", "int", "bool", "str", "enum")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return t11_fmus(tmp_path_factory)


def pair(fmus, ordering="gauss-seidel", order=("a", "b"), n=4) -> Assembly:
    return Assembly(
        name="types",
        experiment=Experiment(step=0.5, t_end=n * 0.5, ordering=ordering, order=order),
        components=(
            Component("a", fmus["types"].name, parameters={
                "p_real": 1.5, "p_int": 7, "p_bool": True, "p_str": "A", "p_enum": 2}),
            Component("b", fmus["types"].name, parameters={"p_str": "B"}),
        ),
        connections=(Connection("a", "b", tuple((f"y_{p}", f"u_{p}") for p in PORTS)),),
        fmu_dir=fmus["types"].parent,
    )


def model(n_steps, order_a_first):
    """The two FMUs by hand (module docstring of qf_t11_types): rows of (a, b) outputs."""
    pa = dict(real=1.5, int=7, bool=True, str="A", enum=2)
    pb = dict(real=0.5, int=10, bool=False, str="B", enum=1)
    ua = dict(real=0.0, int=0, bool=False, str="", enum=1)  # a's inputs: start values

    def step(p, u, n):
        return dict(real=u["real"] + p["real"], int=u["int"] + p["int"] + n,
                    bool=u["bool"] != p["bool"], str=f"{p['str']}{n}:{u['str']}",
                    enum=1 + (u["enum"] + n) % 3)

    ya, yb = dict(pa), dict(pb)
    rows = [(dict(ya), dict(yb))]
    for n in range(1, n_steps + 1):
        if order_a_first:
            ya = step(pa, ua, n)
            yb = step(pb, ya, n)
        else:
            yb = step(pb, ya, n)
            ya = step(pa, ua, n)
        rows.append((dict(ya), dict(yb)))
    return rows


@pytest.mark.parametrize("order", [("a", "b"), ("b", "a")])
def test_every_type_is_connected_recorded_and_typed(fmus, order):
    r = run(pair(fmus, order=order))
    expected = model(4, order[0] == "a")
    dtypes = {"real": np.float64, "int": np.int32, "bool": np.bool_, "enum": np.int32}
    for comp, j in (("a", 0), ("b", 1)):
        for p in PORTS:
            column = r[f"{comp}.y_{p}"]
            if p == "str":
                assert column.dtype.kind == "U"
            else:
                assert column.dtype == dtypes[p], (comp, p, column.dtype)
            assert column.tolist() == [row[j][p] for row in expected], (comp, p)


def test_typed_record_round_trips_through_csv(fmus, tmp_path):
    r = run(pair(fmus))
    path = write_csv(r, tmp_path / "r.csv")
    lines = path.read_text().splitlines()
    assert lines[0].startswith("time,a.y_real,a.y_int,a.y_bool,a.y_str,a.y_enum")
    assert lines[1].split(",")[1:6] == ["1.5", "7", "1", "A", "2"]
    back = read_csv(path)
    assert back["b.y_str"].tolist() == r["b.y_str"].tolist()
    assert back["a.y_int"].tolist() == r["a.y_int"].tolist()


def test_unlike_types_are_refused_naming_both_ends(fmus):
    bad = pair(fmus)
    bad = Assembly(**{**bad.__dict__, "connections": (
        Connection("a", "b", (("y_int", "u_bool"),)),)})
    with pytest.raises(AssemblyError, match=r"a\.y_int is Integer, b\.u_bool is Boolean"):
        check_assembly(bad)
    alike = Assembly(**{**bad.__dict__, "connections": (
        Connection("a", "b", (("y_int", "u_enum"), ("y_enum", "u_int"))),)})
    r = run(alike)  # Enumeration and Integer count as alike
    assert r["b.y_int"][1] == r["a.y_enum"][1] + 10 + 1


def test_start_values_of_every_type_via_with_parameters(fmus):
    r = run(pair(fmus), params={"b.p_bool": True, "b.p_int": -3, "b.p_str": "zz",
                                "b.p_enum": 3, "b.p_real": -1.0})
    assert (r["b.y_bool"][0], r["b.y_int"][0], r["b.y_str"][0], r["b.y_enum"][0],
            r["b.y_real"][0]) == (True, -3, "zz", 3, -1.0)
    with pytest.raises(AssemblyError, match="'p_bool' is Boolean, got 2"):
        run(pair(fmus), params={"b.p_bool": 2})


def test_ssp_round_trip_keeps_typed_connections(fmus, tmp_path):
    from orchestrator.cosim.system.load import load_assembly
    from orchestrator.cosim.system.ssp_writer import write_ssp

    asm = pair(fmus)
    back = load_assembly(write_ssp(asm, tmp_path / "types.ssp"))
    assert back.links() == asm.links()
    assert dict(back.component("a").parameters) == dict(asm.component("a").parameters)
    ours, theirs = run(asm), run(back)
    for name in ours.dtype.names:
        assert ours[name].tolist() == theirs[name].tolist(), name


def test_info_lists_every_type(fmus):
    text = describe(fmus["types"])
    for line in ("y_enum", "Enumeration", "u_str", "String", "p_bool", "Boolean"):
        assert line in text
    assert "feeds through from u" in describe(fmus["feed"])
    assert "every input" in describe(fmus["feednodeps"])
    assert "x[1]" in describe(fmus["state"]) and "k_local" in describe(fmus["state"])
