"""The study file: refusals name the file and the key (exit 2, no traceback); properties."""

from __future__ import annotations

import pytest
import tomllib
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.cli import main
from orchestrator.study.sweep.model import StudyError
from orchestrator.study.sweep.parse import dumps_study, load_study, parse_study
from orchestrator.study.sweep.plan import make_plan
from tests.study.conftest import PAPER, TINY


@pytest.mark.parametrize("change, key", [
    (("draws = 3", "draws = 0"), "draws"),
    (("draws = 3", "draws = 2.5"), "draws"),
    (('dist = "uniform"', 'dist = "cauchy"'), "uncertain[0].dist"),
    (('mode = "factor"', 'mode = "percent"'), "uncertain[0].mode"),
    (("low = 0.8", "low = 1.8"), "uncertain[0].high"),
    (('param = "plant.m"', 'param = "plant.mass"'), "uncertain[0].param"),
    (('position = "pid"', 'position = "lqr"'), "variants[1].position"),
    (('name = "pid"', 'name = "asmc"'), "variants[1].name"),
    (("t_end = 1.0", "t_end = 1.0005"), "t_end"),
    (('"plant.noise_std"', '"plant.noise"'), "set"),
    (('metrics = ["rms_ex"', 'metrics = ["rms_q"'), "metrics"),
    (("seed = 11", "seed = 11\nsamples = 4"), "samples"),
    (("std = 0.1", "std = nan"), "uncertain[1].std"),
    (("std = 0.1", "std = -0.1"), "uncertain[1].std"),
    (("std = 0.1", "std = inf"), "uncertain[1].std"),
])
def test_bad_study_refused_with_exit_2_naming_the_key(tmp_path, capsys, change, key):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace(*change, 1))
    assert TINY != bad.read_text()
    code = main(["sweep", str(bad), "--out", str(tmp_path / "out"), "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 2
    assert str(bad) in err and f"{key} =" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()  # checked before anything starts


def test_bad_options_exit_2(tmp_path, capsys, tiny):
    assert main(["sweep", str(tiny), "--out", str(tmp_path / "o"), "--runs", "0"]) == 2
    err = capsys.readouterr().err
    assert "--runs = 0: must be between 1 and" in err and "Traceback" not in err
    assert main(["sweep", str(tiny), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert "workers = 0: must be an integer >= 1" in err and "Traceback" not in err
    assert main(["sweep", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "missing.toml" in capsys.readouterr().err
    assert not (tmp_path / "o" / "study.toml").exists()


def test_resolved_study_reads_back_equal(tiny, tmp_path):
    study = load_study(tiny)
    again = tmp_path / "again.toml"
    again.write_text(dumps_study(study))
    assert load_study(again) == study
    plan = make_plan(study)
    assert plan.columns == ("plant.m", "plant.x0", "plant.seed")
    specs = list(plan.specs())
    assert [s.run_id for s in specs[:2]] == ["d000000-asmc", "d000000-pid"]
    # common random numbers: both variants of a draw get the same values and seed
    assert specs[0].params == specs[1].params
    assert specs[0].params != specs[2].params


_values = st.one_of(st.none(), st.booleans(), st.integers(-5, 10**7), st.floats(allow_nan=True),
                    st.text(max_size=12), st.lists(st.integers(-3, 3), max_size=3),
                    st.dictionaries(st.text(max_size=6), st.integers(), max_size=2))
_keys = st.sampled_from(["assembly", "seed", "draws", "t_end", "metrics", "set", "noise",
                         "variants", "uncertain", "nominal", "runs", "name", "bogus"])
_uncertain = st.fixed_dictionaries({}, optional={
    "param": st.sampled_from(["plant.m", "plant", "x.y[1]", 3]),
    "dist": st.sampled_from(["uniform", "normal", "lognormal", "grid", "beta"]),
    "mode": st.sampled_from(["absolute", "factor", "offset", "x"]),
    "low": _values, "high": _values, "mean": _values, "std": _values, "sigma": _values,
    "values": _values})
_variant = st.fixed_dictionaries({}, optional={
    "name": st.sampled_from(["a", "b", "", "a b", 1]), "position": _values,
    "attitude": st.sampled_from(["mfismc", "pid", "x"]), "set": _values, "table2": _values})
_doc = st.fixed_dictionaries(
    {"assembly": st.just(str(PAPER))},
    optional={"seed": _values, "draws": _values, "t_end": _values, "metrics": _values,
              "variants": st.lists(_variant, max_size=3),
              "uncertain": st.lists(_uncertain, max_size=3), "nominal": _values,
              "noise": _values, "runs": _values})


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=_doc, extra=st.dictionaries(_keys, _values, max_size=2))
def test_parser_never_crashes_and_every_refusal_names_its_key(doc, extra):
    data = {**doc, **{k: v for k, v in extra.items() if k not in ("assembly",)}}
    try:
        study = parse_study(data, "prop.toml")
    except StudyError as exc:
        assert str(exc).startswith(f"prop.toml: {exc.key} = ")
        top = exc.key.split(".")[0].split("[")[0]
        assert top in data or "= (missing):" in str(exc) or exc.key == "uncertain"
        return
    assert parse_study(tomllib.loads(dumps_study(study)), "prop.toml") == study
