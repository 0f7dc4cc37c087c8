"""Parse, check and write study files (see :mod:`orchestrator.study.sweep.model`)."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

from orchestrator.study.sweep.model import (
    ATTITUDES,
    DEFAULT_METRICS,
    DISTRIBUTIONS,
    MAX_DRAWS,
    METRICS,
    MISSING,
    MODES,
    NAME_RULE,
    PARAM_RULE,
    POSITIONS,
    TABLE2_KEYS,
    TOP_KEYS,
    Study,
    StudyError,
    Uncertain,
    Variant,
)

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

#: The largest x whose exp(x) is a finite float (709.78).
_LOG_MAX = math.log(sys.float_info.max)

__all__ = ["dumps_study", "load_study", "parse_study", "with_overrides"]


def _check_int(value, file, key, low=0, high=MAX_DRAWS):
    if isinstance(value, bool) or not isinstance(value, int):
        raise StudyError(file, key, value, "must be an integer")
    if value < low or (high is not None and value > high):
        rule = f"must be >= {low}" if high is None else f"must be between {low} and {high}"
        raise StudyError(file, key, value, rule)
    return value


def _check_number(value, file, key) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise StudyError(file, key, value, "must be a number")
    if not math.isfinite(value):
        raise StudyError(file, key, value, "must be finite")
    return value


def _check_positive(value, file, key) -> float:
    value = _check_number(value, file, key)
    if value <= 0:
        raise StudyError(file, key, value, "must be > 0")
    return float(value)


def _check_keys(table, allowed, file, where):
    if not isinstance(table, Mapping):
        raise StudyError(file, where, table, "must be a table")
    for key in table:
        if key not in allowed:
            raise StudyError(file, f"{where}.{key}" if where else str(key), table[key],
                             f"unknown key; allowed: {', '.join(allowed)}")


def _param_value(value, file, key):
    if isinstance(value, bool) or isinstance(value, int | str):
        return value
    if isinstance(value, float):
        return _check_number(value, file, key)
    raise StudyError(file, key, value, "must be a number, a boolean or a string")


def _overrides(table, file, where) -> tuple[tuple[str, object], ...]:
    if not isinstance(table, Mapping):
        raise StudyError(file, where, table, "must be a table of \"component.parameter\" = value")
    out = []
    for key, value in table.items():
        if not isinstance(key, str) or not PARAM_RULE.fullmatch(key):
            raise StudyError(file, f"{where}.{key}", value,
                             "the key must be \"component.parameter\"")
        out.append((key, _param_value(value, file, f"{where}.{key}")))
    return tuple(out)


def _parse_variant(i, table, file) -> Variant:
    where = f"variants[{i}]"
    _check_keys(table, ("name", "position", "attitude", "set", "table2"), file, where)
    name = table.get("name", MISSING)
    if not isinstance(name, str) or not NAME_RULE.fullmatch(name):
        raise StudyError(file, f"{where}.name", name,
                         "must be 1-40 letters, digits, '-' or '_', starting alphanumeric")
    for role, choices in (("position", POSITIONS), ("attitude", ATTITUDES)):
        if role in table and table[role] not in choices:
            raise StudyError(file, f"{where}.{role}", table[role],
                             f"must be one of {', '.join(choices)}")
    t2 = table.get("table2")
    if t2 is not None and t2 not in TABLE2_KEYS:
        raise StudyError(file, f"{where}.table2", t2, f"must be one of {', '.join(TABLE2_KEYS)}")
    return Variant(name, table.get("position"), table.get("attitude"),
                   _overrides(table.get("set", {}), file, f"{where}.set"), t2)


def _parse_uncertain(i, table, file) -> Uncertain:
    where = f"uncertain[{i}]"
    if not isinstance(table, Mapping):
        raise StudyError(file, where, table, "must be a table")
    dist = table.get("dist", MISSING)
    if dist not in DISTRIBUTIONS:
        raise StudyError(file, f"{where}.dist", dist,
                         f"must be one of {', '.join(DISTRIBUTIONS)}")
    needed = DISTRIBUTIONS[dist]
    _check_keys(table, ("param", "dist", "mode", *needed), file, where)
    param = table.get("param", MISSING)
    if not isinstance(param, str) or not PARAM_RULE.fullmatch(param):
        raise StudyError(file, f"{where}.param", param,
                         "must be \"component.parameter\" (or an element \"c.p[i]\")")
    mode = table.get("mode", "absolute")
    if mode not in MODES:
        raise StudyError(file, f"{where}.mode", mode, f"must be one of {', '.join(MODES)}")
    args = []
    for key in needed:
        if key not in table:
            raise StudyError(file, f"{where}.{key}", MISSING, f"dist {dist!r} needs {key!r}")
        value = table[key]
        if key == "values":
            if not isinstance(value, list) or not value:
                raise StudyError(file, f"{where}.values", value,
                                 "must be a non-empty array of numbers")
            value = tuple(_check_number(v, file, f"{where}.values") for v in value)
            if len(set(value)) != len(value):
                raise StudyError(file, f"{where}.values", list(value), "repeats a value")
        else:
            value = float(_check_number(value, file, f"{where}.{key}"))
        args.append((key, value))
    a = dict(args)
    if dist == "uniform" and not a["low"] <= a["high"]:
        raise StudyError(file, f"{where}.high", a["high"], "must be >= low")
    if dist in ("normal", "lognormal"):
        spread = "std" if dist == "normal" else "sigma"
        if a[spread] < 0:
            raise StudyError(file, f"{where}.{spread}", a[spread], "must be >= 0")
    if dist == "lognormal" and a["mean"] > _LOG_MAX:
        raise StudyError(file, f"{where}.mean", a["mean"],
                         f"exp(mean), the median of {param}'s lognormal samples, overflows a "
                         f"float: mean must be <= {_LOG_MAX:.2f}")
    return Uncertain(param, dist, mode, tuple(args))


def parse_study(data: Mapping, file: str = "<study>", base_dir: str | Path = ".") -> Study:
    """Build a :class:`Study` from a parsed TOML document.

    Parameters
    ----------
    data : Mapping
        The document.
    file : str
        Its name, for messages.
    base_dir : str or Path
        The folder a relative ``assembly`` is resolved against.

    Returns
    -------
    Study

    Raises
    ------
    StudyError
    """
    _check_keys(data, TOP_KEYS, file, "")
    name = data.get("name", Path(file).stem)
    if not isinstance(name, str):
        raise StudyError(file, "name", name, "must be a string")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise StudyError(file, "description", description, "must be a string")
    assembly = data.get("assembly", MISSING)
    if not isinstance(assembly, str) or not assembly:
        raise StudyError(file, "assembly", assembly, "must be the path of an assembly file")
    path = (Path(base_dir) / assembly).resolve()
    if not path.is_file() and len(Path(assembly).parts) == 1:  # a packaged one's name
        from orchestrator.resources import data_dir

        packaged = data_dir("assemblies")
        names = [assembly] if Path(assembly).suffix else [f"{assembly}.toml", f"{assembly}.ssp"]
        found = [packaged / n for n in names if (packaged / n).is_file()]
        if not found:
            raise StudyError(file, "assembly", assembly,
                             f"no such file ({path}), nor a packaged assembly "
                             f"{' or '.join(names)} in {packaged}")
        path = found[0].resolve()
    if not path.is_file():
        raise StudyError(file, "assembly", assembly, f"no such file ({path})")
    seed = _check_int(data.get("seed", 0), file, "seed", 0, 2**63 - 1)
    t_end = data.get("t_end")
    t_end = None if t_end is None else _check_positive(t_end, file, "t_end")
    metrics = data.get("metrics", list(DEFAULT_METRICS))
    if not isinstance(metrics, list) or not metrics:
        raise StudyError(file, "metrics", metrics, "must be a non-empty array of metric names")
    for m in metrics:
        if m not in METRICS:
            raise StudyError(file, "metrics", m, f"unknown metric; known: {', '.join(METRICS)}")
    if len(set(metrics)) != len(metrics):
        raise StudyError(file, "metrics", metrics, "names a metric twice")
    fixed = _overrides(data.get("set", {}), file, "set")
    noise = data.get("noise", {})
    _check_keys(noise, ("seeds",), file, "noise")
    seeds = noise.get("seeds", [])
    if not isinstance(seeds, list) or not all(isinstance(s, str) and PARAM_RULE.fullmatch(s)
                                              for s in seeds):
        raise StudyError(file, "noise.seeds", seeds,
                         "must be an array of \"component.parameter\" names")
    variants = data.get("variants", MISSING)
    if not isinstance(variants, list) or not variants:
        raise StudyError(file, "variants", variants, "must be a non-empty array of tables")
    variants = tuple(_parse_variant(i, t, file) for i, t in enumerate(variants))
    names = [v.name for v in variants]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise StudyError(file, f"variants[{i}].name", n, "must be unique")
    uncertain = data.get("uncertain", [])
    if not isinstance(uncertain, list):
        raise StudyError(file, "uncertain", uncertain, "must be an array of tables")
    uncertain = tuple(_parse_uncertain(i, t, file) for i, t in enumerate(uncertain))
    params = [u.param for u in uncertain] + list(seeds)
    for i, p in enumerate(params):
        if p in params[:i]:
            key = f"uncertain[{i}].param" if i < len(uncertain) else "noise.seeds"
            raise StudyError(file, key, p, "names a parameter already made uncertain")
    grid = math.prod(len(u.arg("values")) for u in uncertain if u.dist == "grid")
    has_grid = any(u.dist == "grid" for u in uncertain)
    if has_grid and grid > MAX_DRAWS:
        raise StudyError(file, "uncertain", grid, f"the grid has more than {MAX_DRAWS} points")
    if "draws" in data:
        draws = _check_int(data["draws"], file, "draws", 1)
        if has_grid and draws != grid:
            raise StudyError(file, "draws", draws,
                             f"a grid study has one draw per grid point ({grid}); omit draws")
    else:
        draws = grid if has_grid else 1
    nominal = data.get("nominal", True)
    if not isinstance(nominal, bool):
        raise StudyError(file, "nominal", nominal, "must be true or false")
    runs = data.get("runs")
    if runs is not None:
        _check_int(runs, file, "runs", 1)
    fmu_dir = data.get("fmu_dir")
    if fmu_dir is not None:
        fmu_dir = _check_folder(fmu_dir, file, "fmu_dir", base_dir)
    return Study(str(path), variants, uncertain, seed, draws, t_end, tuple(metrics), fixed,
                 tuple(seeds), nominal, runs, fmu_dir, name, description, file)


def _check_folder(value, file: str, key: str, base_dir: str | Path) -> str:
    """An existing folder (relative to ``base_dir``), as an absolute path."""
    if not isinstance(value, str) or not value:
        raise StudyError(file, key, value, "must be the path of a folder")
    path = (Path(base_dir) / value).resolve()
    if not path.is_dir():
        raise StudyError(file, key, value, f"no such folder ({path})")
    return str(path)


def load_study(path: str | Path) -> Study:
    """Read and check a study file (raises :class:`StudyError`, never another error)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StudyError(str(path), "(file)", str(path), "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(str(path), "(file)", str(path), f"cannot read it ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(str(path), "(syntax)", str(path), f"not valid TOML: {exc}") from None
    return parse_study(data, str(path), path.parent)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        text = repr(v)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def _inline(pairs) -> str:
    return "{ " + ", ".join(f"{json.dumps(k)} = {_value(v)}" for k, v in pairs) + " }"


def dumps_study(study: Study) -> str:
    """The resolved study as TOML; :func:`parse_study` reads it back to an equal Study."""
    lines = [f"name = {_value(study.name)}", f"description = {_value(study.description)}",
             f"assembly = {_value(study.assembly)}", f"seed = {study.seed}",
             f"draws = {study.draws}"]
    if study.t_end is not None:
        lines.append(f"t_end = {_value(study.t_end)}")
    if study.runs is not None:
        lines.append(f"runs = {study.runs}")
    if study.fmu_dir is not None:
        lines.append(f"fmu_dir = {_value(study.fmu_dir)}")
    lines += [f"metrics = {_value(list(study.metrics))}", f"nominal = {_value(study.nominal)}",
              f"set = {_inline(study.fixed)}", f"noise = {{ seeds = {_value(study.noise_seeds)} }}"]
    for v in study.variants:
        lines += ["", "[[variants]]", f"name = {_value(v.name)}"]
        for key in ("position", "attitude", "table2"):
            if getattr(v, key) is not None:
                lines.append(f"{key} = {_value(getattr(v, key))}")
        lines.append(f"set = {_inline(v.params)}")
    for u in study.uncertain:
        lines += ["", "[[uncertain]]", f"param = {_value(u.param)}", f"dist = {_value(u.dist)}",
                  f"mode = {_value(u.mode)}"]
        lines += [f"{k} = {_value(a)}" for k, a in u.args]
    return "\n".join(lines) + "\n"


def with_overrides(study: Study, runs: int | None = None, t_end: float | None = None,
                   fmu_dir: str | None = None) -> Study:
    """Apply ``--runs``, ``--t-end`` and ``--fmu-dir`` (None keeps the study's), checked.

    Raises
    ------
    StudyError
        Naming the option.
    """
    out = study
    if runs is not None:
        _check_int(runs, study.source, "--runs", 1)
        out = replace(out, runs=runs)
    if t_end is not None:
        out = replace(out, t_end=_check_positive(t_end, study.source, "--t-end"))
    if fmu_dir is not None:
        out = replace(out, fmu_dir=_check_folder(fmu_dir, "command line", "--fmu-dir", "."))
    return out
