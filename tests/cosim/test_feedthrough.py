"""Issue 11, points 2 and 8: direct feedthrough and algebraic loops.

Chain: source ``s`` (value at t_{k+1} after its step) -> feed ``f1`` (y = 2u + 1, computed
by its getter) -> feed ``f2`` (y = -3u + 0.5) -> latch ``p`` (a), and f1 -> p (b). The
master is checked against :func:`reference`, a loop written directly on
``fmpy.fmi2.FMU2Slave`` that follows the rules of docs/cosim.md with fixed-point passes
(rather than the master's dependency order), under both orderings and two stepping
orders, and against values by hand.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from orchestrator.cosim.master import run
from orchestrator.cosim.system.checks import check_assembly
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.model import Assembly, Component, Connection, Experiment
from tests.cosim.t11_common import t11_fmus

RECORD = ("s.y", "f1.y", "f1.w", "f2.y", "f2.w", "p.xa", "p.xb")
#: Which outputs feed through from which input (what the FMUs declare).
FEEDS = {("f1", "y"): "u", ("f2", "y"): "u"}
#: The chain's wiring, written out by hand for the reference loop: (source, output,
#: target, input). :func:`reference` reads this table, never ``Assembly.links()`` (the
#: code under test), so a connection the master loses shows up as a difference.
LINKS = (("s", "y", "f1", "u"), ("f1", "y", "f2", "u"), ("f2", "y", "p", "a"),
         ("f1", "y", "p", "b"))


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return t11_fmus(tmp_path_factory)


def chain(fmus, ordering, order, n=6, h=0.25) -> Assembly:
    return Assembly(
        name="feed",
        experiment=Experiment(step=h, t_end=n * h, ordering=ordering, order=order),
        components=(
            Component("s", fmus["source"].name, parameters={"y0": 10.0}),
            Component("f1", fmus["feed"].name, parameters={"g": 2.0, "c": 1.0}),
            Component("f2", fmus["feed"].name, parameters={"g": -3.0, "c": 0.5}),
            Component("p", fmus["latch"].name, parameters={"x0": -1.0}),
        ),
        connections=(
            Connection("s", "f1", (("y", "u"),)),
            Connection("f1", "f2", (("y", "u"),)),
            Connection("f2", "p", (("y", "a"),)),
            Connection("f1", "p", (("y", "b"),)),
        ),
        record=RECORD,
        fmu_dir=fmus["source"].parent,
    )


class _Slaves:
    def __init__(self, asm: Assembly):
        self.asm = asm
        self.slaves, self.vr = {}, {}
        for comp in asm.components:
            path = str(asm.fmu_path(comp.name))
            md = read_model_description(path, validate=False)
            self.vr[comp.name] = {v.name: v.valueReference for v in md.modelVariables}
            self.slaves[comp.name] = FMU2Slave(
                guid=md.guid, unzipDirectory=extract(path),
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName=comp.name)
        self.links = list(LINKS)
        self.outputs = {c.name: [o.split(".")[1] for o in RECORD if o.startswith(c.name + ".")]
                        + [lk[1] for lk in self.links if lk[0] == c.name]
                        for c in asm.components}
        self.values: dict[tuple[str, str], float] = {}

    def read(self, comp, names):
        vals = self.slaves[comp].getReal([self.vr[comp][n] for n in names])
        self.values.update({(comp, n): v for n, v in zip(names, vals, strict=True)})

    def set_inputs(self, comp, only=None):
        links = [lk for lk in self.links if lk[2] == comp and (only is None or lk[3] in only)]
        if links:
            self.slaves[comp].setReal([self.vr[comp][lk[3]] for lk in links],
                                      [self.values[(lk[0], lk[1])] for lk in links])

    def propagate(self, every_input: bool):
        """Fixed-point passes: set inputs, re-read the feedthrough outputs."""
        for _ in range(len(self.slaves) + 1):
            for comp in self.slaves:
                feeds = {i for (c, _), i in FEEDS.items() if c == comp}
                if every_input:
                    self.set_inputs(comp)
                elif feeds:
                    self.set_inputs(comp, feeds)
                outs = [o for (c, o) in FEEDS if c == comp]
                if outs:
                    self.read(comp, outs)


def reference(asm: Assembly) -> dict[str, list[float]]:
    """The rules of docs/cosim.md on FMU2Slave (Real ports only)."""
    ref = _Slaves(asm)
    exp = asm.experiment
    n = round((exp.t_end - exp.t_start) / exp.step)
    rows = []
    for comp in asm.components:
        slave = ref.slaves[comp.name]
        slave.instantiate()
        slave.setupExperiment(startTime=exp.t_start, stopTime=exp.t_start + n * exp.step)
        for var, value in comp.parameters.items():
            slave.setReal([ref.vr[comp.name][var]], [float(value)])
    try:
        for slave in ref.slaves.values():
            slave.enterInitializationMode()
        for comp in ref.slaves:
            ref.read(comp, ref.outputs[comp])
        ref.propagate(every_input=True)
        for slave in ref.slaves.values():
            slave.exitInitializationMode()
        for comp in ref.slaves:
            ref.read(comp, ref.outputs[comp])
        ref.propagate(every_input=True)
        for k in range(n):
            rows.append([ref.values[tuple(c.split("."))] for c in RECORD])
            t = exp.t_start + k * exp.step
            for comp in exp.order:
                ref.set_inputs(comp)
                ref.slaves[comp].doStep(t, exp.step)
                if exp.ordering == "gauss-seidel":
                    ref.read(comp, ref.outputs[comp])
            if exp.ordering == "jacobi":
                for comp in exp.order:
                    ref.read(comp, ref.outputs[comp])
            else:
                ref.propagate(every_input=False)
        rows.append([ref.values[tuple(c.split("."))] for c in RECORD])
    finally:
        for slave in ref.slaves.values():
            slave.terminate()
            slave.freeInstance()
    return {c: [row[j] for row in rows] for j, c in enumerate(RECORD)}


ORDERS = [("s", "f1", "f2", "p"), ("p", "f2", "f1", "s")]


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("order", ORDERS, ids=["downstream", "upstream"])
def test_master_equals_the_reference_loop(fmus, ordering, order):
    asm = chain(fmus, ordering, order)
    ours = run(asm)
    theirs = reference(asm)
    for name in RECORD:
        assert ours[name].tolist() == theirs[name], name


def test_row_zero_holds_consistent_feedthrough_values(fmus):
    for ordering in ("gauss-seidel", "jacobi"):
        r = run(chain(fmus, ordering, ORDERS[1]))
        assert (r["s.y"][0], r["f1.y"][0], r["f2.y"][0]) == (10.0, 21.0, -62.5)


@pytest.mark.parametrize("order", ORDERS, ids=["downstream", "upstream"])
def test_gauss_seidel_rows_are_consistent_whatever_the_order(fmus, order):
    r = run(chain(fmus, "gauss-seidel", order))
    np.testing.assert_array_equal(r["f1.y"], 2 * r["s.y"] + 1)
    np.testing.assert_array_equal(r["f2.y"], -3 * r["f1.y"] + 0.5)
    # the latch applies over step k what it reads when it steps: stepped before s, the
    # values at t_k; after s (and the feeds), s's update of this step, t_{k+1}
    late = order.index("p") > order.index("s")
    np.testing.assert_array_equal(r["p.xa"][1:], r["f2.y"][1:] if late else r["f2.y"][:-1])
    np.testing.assert_array_equal(r["p.xb"][1:], r["f1.y"][1:] if late else r["f1.y"][:-1])


def test_jacobi_adds_one_step_of_delay_per_feedthrough_hop(fmus):
    r = run(chain(fmus, "jacobi", ORDERS[0]))
    np.testing.assert_array_equal(r["f1.y"][1:], 2 * r["s.y"][:-1] + 1)
    np.testing.assert_array_equal(r["f2.y"][1:], -3 * r["f1.y"][:-1] + 0.5)


def test_a_loop_of_feedthrough_is_refused_naming_the_cycle(fmus):
    asm = chain(fmus, "gauss-seidel", ORDERS[0])
    looped = dataclasses.replace(asm, connections=(
        Connection("f1", "f2", (("y", "u"),)), Connection("f2", "f1", (("y", "u"),))),
        record=("f1.y",))
    with pytest.raises(AssemblyError) as info:
        check_assembly(looped)
    text = str(info.value)
    assert "algebraic loop" in text
    assert "f1.y -> f2.u (f2.y depends on u)" in text
    assert "f2.y -> f1.u (f1.y depends on u)" in text


def test_undeclared_dependencies_mean_every_input_and_feedthrough_false(fmus):
    """pythonfmu writes no dependencies: FMI 2.0 reads that as 'every input', so a loop
    of two such FMUs is refused; ``feedthrough = false`` on one of them (an FMU whose
    outputs do not in fact feed through) accepts it."""
    comps = (Component("a", fmus["feednodeps"].name), Component("b", fmus["feednodeps"].name))
    asm = Assembly(
        name="nodeps",
        experiment=Experiment(step=0.5, t_end=1.0, ordering="jacobi"),
        components=comps,
        connections=(Connection("a", "b", (("w", "u"),)), Connection("b", "a", (("w", "u"),))),
        fmu_dir=fmus["feednodeps"].parent,
    )
    with pytest.raises(AssemblyError, match=r"a\.w -> b\.u \(b\.w depends on u\)"):
        check_assembly(asm)
    fixed = dataclasses.replace(asm, components=(
        comps[0], dataclasses.replace(comps[1], feedthrough=False)))
    checked = check_assembly(fixed)
    assert {c: dict(v) for c, v in checked.feedthrough.items()} == {
        "a": {"y": ("u",), "w": ("u",)}}
    assert run(fixed)["b.w"].tolist() == [0.0, 1.0, 2.0]


def test_fmus_without_feedthrough_cost_no_extra_call(fmus):
    from orchestrator.cosim.system.load import load_assembly
    from orchestrator.study.common import PAPER_ASSEMBLY

    paper = check_assembly(load_assembly(PAPER_ASSEMBLY))
    assert paper.step_propagation == () and dict(paper.feedthrough) == {}
    checked = check_assembly(chain(fmus, "gauss-seidel", ORDERS[0]))
    assert [(op.kind, op.component, op.names) for op in checked.step_propagation] == [
        ("set", "f1", ("u",)), ("get", "f1", ("y",)), ("set", "f2", ("u",)),
        ("get", "f2", ("y",))]


def test_ssp_keeps_every_component_setting(fmus, tmp_path):
    """TOML -> SSP -> TOML gives the same assembly: ``feedthrough = false``, ``every`` and the
    role travel in our component annotation, so the exported loop runs as the TOML does
    (export-ssp dropped ``feedthrough``, and the SSP was refused as an algebraic loop)."""
    from orchestrator.cosim.system.load import load_assembly
    from orchestrator.cosim.system.ssp_writer import write_ssp
    from orchestrator.cosim.system.toml_writer import write_assembly

    comps = (Component("a", fmus["feednodeps"].name, role="left"),
             Component("b", fmus["feednodeps"].name, role="right", every=2, feedthrough=False))
    asm = Assembly(
        name="nodeps",
        experiment=Experiment(step=0.5, t_end=2.0, ordering="jacobi"),
        components=comps,
        connections=(Connection("a", "b", (("w", "u"),)), Connection("b", "a", (("w", "u"),))),
        fmu_dir=fmus["feednodeps"].parent,
    )
    toml = write_assembly(asm, tmp_path / "nodeps.toml")
    from_toml = load_assembly(toml)
    back = load_assembly(write_ssp(from_toml, tmp_path / "nodeps.ssp"))
    assert [(c.name, c.role, c.every, c.feedthrough) for c in back.components] == [
        ("a", "left", 1, True), ("b", "right", 2, False)]
    again = load_assembly(write_assembly(back, tmp_path / "again.toml"))
    assert again.components == from_toml.components
    assert again.connections == from_toml.connections
    assert again.experiment == from_toml.experiment
    np.testing.assert_array_equal(run(back)["b.w"], run(from_toml)["b.w"])
