"""Assembly files: parsing, checking against model descriptions, variants, writing."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "fmu_src"))

import qf_test_build  # noqa: E402

from orchestrator.cosim.description import fmu_info, read_interval_outputs  # noqa: E402
from orchestrator.cosim.record import read_csv, read_npz, write_csv, write_npz  # noqa: E402
from orchestrator.cosim.system.checks import check_assembly, time_grid  # noqa: E402
from orchestrator.cosim.system.errors import AssemblyError  # noqa: E402
from orchestrator.cosim.system.load import load_assembly  # noqa: E402
from orchestrator.cosim.system.toml_reader import parse_assembly  # noqa: E402
from orchestrator.cosim.system.toml_writer import write_assembly  # noqa: E402


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    return qf_test_build.build_test_fmus(tmp_path_factory.mktemp("test_fmus"))


def assembly_text(fmu_dir: Path) -> str:
    return textwrap.dedent(
        f"""\
        name = "small"
        description = "source, controller, plant"
        fmu_dir = "{fmu_dir.as_posix()}"

        [experiment]
        step = 0.01
        t_end = 0.1
        order = ["ctrl", "plant", "src"]

        [components.src]
        fmu = "QfTestSource.fmu"
        role = "trajectory"
        [components.src.parameters]
        y0 = 1.0
        rate = 2

        [components.ctrl]
        fmu = "QfTestGain.fmu"
        role = "controller"
        every = 2
        [components.ctrl.parameters]
        k = 0.5

        [components.plant]
        fmu = "QfTestLatch.fmu"
        role = "plant"

        [[connections]]
        from = "src"
        to = "ctrl"
        signals = ["y->u"]

        [[connections]]
        from = "ctrl"
        to = "plant"
        signals = ["y -> a", "z->b"]

        [[connections]]
        from = "plant"
        to = "ctrl"
        signals = ["xa->v"]

        [record]
        signals = ["plant.*", "ctrl.y", "src.y"]
        """
    )


@pytest.fixture
def assembly_file(fmus, tmp_path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(assembly_text(fmus["source"].parent))
    return path


def test_load_and_check(assembly_file, fmus):
    asm = load_assembly(assembly_file)
    assert asm.name == "small" and asm.source == assembly_file.resolve()
    assert asm.experiment.ordering == "gauss-seidel"  # default when an order is given
    assert asm.experiment.t_start == 0.0
    assert asm.component_names == ("src", "ctrl", "plant")
    assert asm.component("ctrl").every == 2 and asm.component("plant").every == 1
    assert dict(asm.component("src").parameters) == {"y0": 1.0, "rate": 2}
    assert asm.by_role("plant")[0].name == "plant"
    assert [str(link) for link in asm.links()] == [
        "src.y -> ctrl.u", "ctrl.y -> plant.a", "ctrl.z -> plant.b", "plant.xa -> ctrl.v",
    ]
    assert asm.fmu_path("plant") == fmus["latch"].resolve()
    checked = check_assembly(asm)
    assert checked.n_steps == 10 and checked.step == 0.01 and checked.t_end == 10 * 0.01
    assert checked.order == ("ctrl", "plant", "src")
    assert checked.sources["plant"] == (("a", "ctrl", "y"), ("b", "ctrl", "z"))
    assert checked.columns[:2] == (("plant", "xa"), ("plant", "xb"))
    assert checked.columns[-2:] == (("ctrl", "y"), ("src", "y"))
    assert checked.outputs["ctrl"] == ("y", "z")  # connected or recorded only
    assert checked.parameters["src"]["rate"] == 2 and checked.parameters["ctrl"]["k"] == 0.5
    assert checked.is_interval("ctrl", "y") and not checked.is_interval("plant", "xa")


def test_relative_fmu_dir_and_override(fmus, tmp_path):
    folder = tmp_path / "assemblies"
    folder.mkdir()
    text = assembly_text(fmus["source"].parent).replace(
        f'fmu_dir = "{fmus["source"].parent.as_posix()}"', 'fmu_dir = "../nowhere"'
    )
    path = folder / "a.toml"
    path.write_text(text)
    with pytest.raises(AssemblyError, match="'src': FMU file not found"):
        load_assembly(path)
    asm = load_assembly(path, check=False)
    assert asm.fmu_dir == (tmp_path / "nowhere").resolve()
    asm = load_assembly(path, fmu_dir=fmus["source"].parent)
    assert asm.fmu_dir == fmus["source"].parent.resolve()


def test_round_trip(assembly_file, tmp_path):
    asm = load_assembly(assembly_file).with_parameters(
        {"ctrl.y0": -1.0, "src.fail_mode": 0, "plant.x0": 1e-300}
    )
    out = tmp_path / "sub" / "copy.toml"
    out.parent.mkdir()
    write_assembly(asm, out)
    again = load_assembly(out)
    assert again == asm
    assert 'fmu_dir = "../' in out.read_text()  # written relative to the new file
    assert not [p for p in out.parent.iterdir() if p.name != "copy.toml"]  # no temp files


def test_parameter_lists_expand_to_fmi_array_names(tmp_path):
    data = {
        "experiment": {"step": 0.1, "t_end": 1.0},
        "components": {"c": {"fmu": "x.fmu", "parameters": {
            "v": [1.0, 2.0], "G": [[1, 2], [3, 4]], "s": 3}}},
    }
    asm = parse_assembly(data, tmp_path)
    assert dict(asm.component("c").parameters) == {
        "v[1]": 1.0, "v[2]": 2.0, "G[1,1]": 1, "G[1,2]": 2, "G[2,1]": 3, "G[2,2]": 4, "s": 3,
    }
    asm = asm.with_parameters({"c.G": [[5, 6], [7, 8]], "c.F1[1,1]": 0.5})
    params = asm.component("c").parameters
    assert params["G[2,1]"] == 7 and params["F1[1,1]"] == 0.5 and params["s"] == 3
    assert asm.experiment.ordering == "jacobi"  # no order given
    text = (tmp_path / "w.toml")
    write_assembly(asm, text)
    assert '"G[1,1]" = 5' in text.read_text()
    assert load_assembly(text, check=False) == asm
    with pytest.raises(AssemblyError, match="ragged"):
        parse_assembly({**data, "components": {"c": {"fmu": "x", "parameters": {
            "G": [[1, 2], 3]}}}}, tmp_path)


@pytest.mark.parametrize(
    ("edit", "pattern"),
    [
        (lambda t: t.replace("every = 2", "evry = 2"), r"unknown key 'evry'; did you mean 'every'"),
        (lambda t: t.replace("t_end = 0.1", "t_ed = 0.1"), r"unknown key 't_ed'"),
        (lambda t: t.replace("every = 2", "every = 0"), r"'every' must be an integer >= 1"),
        (lambda t: t.replace('signals = ["y->u"]', 'signals = "y->u"'), r"must be a list"),
        (lambda t: t.replace('"ctrl.y"', '"ctrl"'), r"expected 'component.variable'"),
        (lambda t: t.replace("step = 0.01", "step = -0.01"), r"step must be positive"),
        (lambda t: t.replace('fmu = "QfTestGain.fmu"\n', ""), r"missing 'fmu'"),
        (lambda t: t + "[oops]\n", r"unknown key 'oops'"),
        (lambda t: t.replace("name = ", "name = = "), r"not valid TOML"),
    ],
)
def test_structure_errors(assembly_file, edit, pattern):
    assembly_file.write_text(edit(assembly_file.read_text()))
    with pytest.raises(AssemblyError, match=pattern):
        load_assembly(assembly_file)


@pytest.mark.parametrize(
    ("edit", "pattern"),
    [
        (lambda t: t.replace("k = 0.5", "kk = 0.5"),
         r"component 'ctrl' \(QfTestGain.fmu\): no parameter 'kk'; did you mean 'k'\?"),
        (lambda t: t.replace("rate = 2", "rate = true"), r"'rate' is Integer, got True"),
        (lambda t: t.replace("k = 0.5", 'k = "x"'), r"'k' is Real, got 'x'"),
        (lambda t: t.replace('"xa->v"', '"xa->y"'), r"ctrl\.y is an output, not an input"),
        (lambda t: t.replace('"xa->v"', '"a->v"'), r"plant\.a is an input, not an output"),
        (lambda t: t.replace('"xa->v"', '"xa->u"'), r"input ctrl\.u is connected twice"),
        (lambda t: t.replace('to = "ctrl"\nsignals = ["xa->v"]', 'to = "ctr"\nsignals = '
                             '["xa->v"]'), r"no component 'ctr'; did you mean 'ctrl'\?"),
        (lambda t: t.replace('order = ["ctrl", "plant", "src"]', 'order = ["ctrl", "plant"]'),
         r"order: missing src"),
        (lambda t: t.replace('order = ["ctrl", "plant", "src"]',
                             'order = ["ctrl", "plant", "src", "src"]'), r"more than once"),
        (lambda t: t.replace('order = ["ctrl", "plant", "src"]',
                             'order = ["ctrl", "plant", "sr"]'),
         r"order: no component 'sr'; did you mean 'src'\?"),
        (lambda t: t.replace('order = ["ctrl", "plant", "src"]', 'ordering = "gauss-seidel"'),
         r"gauss-seidel needs an 'order'"),
        (lambda t: t.replace("t_end = 0.1", "t_end = 0.105"), r"not a positive integer multiple"),
        (lambda t: t.replace("t_end = 0.1", "t_end = 0.09"), r"every = 2, but the run has 9"),
        (lambda t: t.replace('"src.y"', '"src.rate"'),
         r"src\.rate is a Integer parameter, not an output; only outputs are recorded"),
        (lambda t: t.replace('"src.y"', '"src.yy"'), r"no output 'yy'; did you mean 'y'\?"),
    ],
)
def test_errors_against_model_descriptions(assembly_file, edit, pattern):
    assembly_file.write_text(edit(assembly_file.read_text()))
    with pytest.raises(AssemblyError, match=pattern):
        load_assembly(assembly_file)


def test_variants(assembly_file, fmus):
    asm = load_assembly(assembly_file)
    changed = asm.with_experiment(step=0.02, t_end=0.4, ordering="jacobi")
    assert changed.experiment.step == 0.02 and changed.experiment.ordering == "jacobi"
    assert changed.experiment.order == asm.experiment.order
    assert asm.experiment.step == 0.01  # frozen: the original is unchanged
    with pytest.raises(AssemblyError, match="did you mean 'step'"):
        asm.with_experiment(stp=0.1)
    with pytest.raises(AssemblyError, match="no component 'plnt'; did you mean 'plant'"):
        asm.with_parameters({"plnt.x0": 1.0})
    with pytest.raises(AssemblyError, match="'component.parameter'"):
        asm.with_parameters({"x0": 1.0})
    # swap the controller's FMU: parameters the new FMU lacks are dropped and reported
    swapped, dropped = asm.with_parameters({"ctrl.y0": 3.0}).with_fmu(
        "ctrl", fmus["source"].name
    )
    assert dropped == ("k",)
    assert dict(swapped.component("ctrl").parameters) == {"y0": 3.0}
    assert swapped.component("ctrl").fmu == "QfTestSource.fmu"
    with pytest.raises(AssemblyError, match="has no input 'u'"):
        check_assembly(swapped)  # the source has no inputs
    by_role, dropped = asm.with_role_fmu("controller", fmus["gain"].name)
    assert by_role == asm and dropped == {"ctrl": ()}
    with pytest.raises(AssemblyError, match="no component of role 'plnt'; did you mean 'plant'"):
        asm.with_role_fmu("plnt", fmus["latch"].name)
    with pytest.raises(AssemblyError, match="FMU file not found"):
        asm.with_fmu("ctrl", "Missing.fmu")
    assert asm.with_record(None).record is None
    assert check_assembly(asm.with_record(None)).columns[0] == ("src", "y")


def test_time_grid_uses_the_integer_count(assembly_file):
    asm = load_assembly(assembly_file)
    t0, h, n = time_grid(asm.with_experiment(step=0.1, t_end=100.0, t_start=0.0).experiment)
    assert (t0, h, n) == (0.0, 0.1, 1000)
    assert time_grid(asm.with_experiment(step=0.001, t_end=100.0).experiment)[2] == 100000
    with pytest.raises(AssemblyError):
        time_grid(asm.with_experiment(step=0.001, t_end=100.0000002).experiment)


def test_interval_annotation_is_read(fmus):
    assert fmu_info(fmus["gain"]).interval_outputs == {"y", "z"}
    assert fmu_info(fmus["latch"]).interval_outputs == {"a_act"}
    assert fmu_info(fmus["source"]).interval_outputs == frozenset()
    xml = (
        '<fmiModelDescription><VendorAnnotations><Tool name="other"><Timing interval="q"/>'
        '</Tool><Tool name="quadfmu"><Timing interval=" w1  w2 T_act"/></Tool>'
        "</VendorAnnotations></fmiModelDescription>"
    )
    assert read_interval_outputs(xml) == ("w1", "w2", "T_act")
    assert read_interval_outputs("<fmiModelDescription/>") == ()


def test_annotation_naming_no_output_is_refused(fmus, tmp_path):
    import shutil

    bad = tmp_path / "Bad.fmu"
    shutil.copy(fmus["source"], bad)
    qf_test_build.add_timing_annotation(bad, ["y", "nope"])
    with pytest.raises(ValueError, match="'nope'"):
        fmu_info(bad)


def test_record_files(tmp_path):
    dtype = np.dtype([("time", "f8"), ("a.x", "f8"), ("a.w", "f8")])
    rec = np.zeros(3, dtype=dtype)
    rec["time"] = [0.0, 0.1, 0.30000000000000004]
    rec["a.x"] = [1 / 3, -np.inf, 1e-310]
    rec["a.w"] = [2.0, 3.0, np.nan]
    path = write_csv(rec, tmp_path / "r.csv")
    lines = path.read_text().splitlines()
    assert lines[0] == "time,a.x,a.w"
    assert lines[-1].endswith(",") and "nan" not in path.read_text()
    back = read_csv(path)
    assert back.dtype == dtype
    assert np.array_equal(back.view("f8"), rec.view("f8"), equal_nan=True)  # bit for bit
    write_csv(rec[:0], path)  # overwrite atomically, empty record
    assert len(read_csv(path)) == 0 and read_csv(path).dtype == dtype
    npz = write_npz(rec, tmp_path / "r.npz", metadata={"assembly": "x"})
    back, meta = read_npz(npz)
    assert meta == {"assembly": "x"} and back.dtype == dtype
    assert np.array_equal(back.view("f8"), rec.view("f8"), equal_nan=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv", "r.npz"]
