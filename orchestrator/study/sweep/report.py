"""report.md and its figures for a study (from the rows, nothing re-flown).

Statistics use the random draws only (draw >= 0); the nominal flights (draw -1) appear
in the robust Table 2. Smaller is better for every metric. The paired comparison uses
the draws both variants flew successfully (common random numbers): the median of the
paired differences a - b with a percentile-bootstrap 95 % interval (2,000 resamples,
seeded from the study seed), and the fraction of draws each variant wins.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write
from orchestrator.study.report import PAPER_TABLE2, save_figure
from orchestrator.study.sweep.plan import NOMINAL_DRAW

__all__ = ["bootstrap_median", "paired", "percentiles", "write_report"]

BOOTSTRAP = 2000
WORST = 3
#: below this many successful draws the report calls its percentiles and intervals rough
ROUGH_BELOW = 20
_BOOT_KEY = 0xB007


def _quoted(path: Path) -> str:
    import shlex

    return shlex.quote(str(path))


def _values(rows, variant, metric):
    return np.array([r[metric] for r in rows if r["variant"] == variant and r["draw"] >= 0
                     and r["status"] == "ok" and math.isfinite(r[metric])], dtype=float)


def percentiles(rows, variant, metric) -> tuple[float, float, float, int, int]:
    """(p5, p50, p95, successful runs, failed runs) of one variant and metric."""
    mine = [r for r in rows if r["variant"] == variant and r["draw"] >= 0]
    failed = sum(r["status"] != "ok" for r in mine)
    x = _values(rows, variant, metric)
    if not x.size:
        return (math.nan, math.nan, math.nan, 0, failed)
    p5, p50, p95 = np.percentile(x, [5, 50, 95])
    return (float(p5), float(p50), float(p95), int(x.size), failed)


def bootstrap_median(diff: np.ndarray, rng: np.random.Generator) -> tuple[float, float]:
    """Percentile-bootstrap 95 % interval of the median of ``diff``."""
    if diff.size == 0:
        return (math.nan, math.nan)
    idx = rng.integers(0, diff.size, size=(BOOTSTRAP, diff.size))
    meds = np.median(diff[idx], axis=1)
    lo, hi = np.percentile(meds, [2.5, 97.5])
    return (float(lo), float(hi))


def paired(rows, a, b, metric, seed: int) -> dict:
    """The paired comparison of variants a and b on one metric (see the module docstring)."""
    by = {}
    for r in rows:
        if r["draw"] >= 0 and r["status"] == "ok" and math.isfinite(r[metric]):
            by.setdefault(r["draw"], {})[r["variant"]] = r[metric]
    pairs = [(v[a], v[b]) for _, v in sorted(by.items()) if a in v and b in v]
    x = np.array(pairs, dtype=float).reshape(-1, 2)
    diff = x[:, 0] - x[:, 1]
    rng = np.random.default_rng(np.random.SeedSequence([seed, _BOOT_KEY]))
    lo, hi = bootstrap_median(diff, rng)
    n = diff.size
    return {"n": n, "median": float(np.median(diff)) if n else math.nan, "lo": lo, "hi": hi,
            "a_wins": float(np.mean(diff < 0)) if n else math.nan,
            "b_wins": float(np.mean(diff > 0)) if n else math.nan}


def _fmt(x) -> str:
    if isinstance(x, float) and not math.isfinite(x):
        return "—"
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def _shown(metric: str, value):
    """A metric's value and unit as the report shows them (angles in degrees; runs.csv
    keeps radians): :func:`orchestrator.study.report.for_people`."""
    from orchestrator.study.report import for_people, metric_unit

    return for_people(value, metric_unit(metric))


def _unit(metric: str) -> str:
    return _shown(metric, 0.0)[1]


def _boxplot(rows, variants, metric, path: Path) -> None:
    from orchestrator.study.report import pyplot

    plt = pyplot()

    data = [_shown(metric, _values(rows, v, metric))[0] for v in variants]
    fig, ax = plt.subplots(figsize=(1.3 * len(variants) + 2.5, 3.6))
    keep = [(v, d) for v, d in zip(variants, data, strict=True) if d.size]
    if keep:
        ax.boxplot([d for _, d in keep], whis=(5, 95), showfliers=True)
        ax.set_xticks(range(1, len(keep) + 1), [v for v, _ in keep], rotation=20)
        positive = all((d > 0).all() for _, d in keep)
        if positive and max(d.max() for _, d in keep) > 20 * min(d.min() for _, d in keep):
            ax.set_yscale("log")
    ax.set_title(f"{metric} per variant (whiskers 5-95 %)")
    ax.set_ylabel(f"{metric} [{_unit(metric) or '1'}]")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=100)


def _table2(plan, rows, lines):
    tagged = [v for v in plan.study.variants if v.table2]
    if not tagged:
        return
    nominal = {r["variant"]: r for r in rows if r["draw"] == NOMINAL_DRAW}
    lines += ["## Robust Table 2", "",
              "RMS position errors, m. *Paper*: Table 2 (0-100 s, nominal plant). "
              "*Nominal*: this study's nominal flight. *Robust*: median [5 %, 95 %] over "
              "the draws (failed draws excluded, counted apart).", "",
              "| variant | paper row | axis | paper | nominal | robust median [5 %, 95 %] | "
              "failed |", "|---|---|---|---|---|---|---|"]
    for v in tagged:
        paper = PAPER_TABLE2[v.table2]
        for axis in ("x", "y", "z"):
            m = f"rms_e{axis}"
            p5, p50, p95, _, failed = percentiles(rows, v.name, m)
            nom = nominal.get(v.name)
            nom_text = _fmt(float(nom[m])) if nom and nom["status"] == "ok" else "—"
            lines.append(f"| {v.name} | {v.table2} | e_{axis} | {paper[m]:.5f} | {nom_text} | "
                         f"{_fmt(p50)} [{_fmt(p5)}, {_fmt(p95)}] | {failed} |")
    lines.append("")


def resolved_t_end(plan) -> float | None:
    """The flight length the runs flew: the study's ``t_end`` (``--t-end`` included), else
    the assembly's (None when neither gives one: the FMUs' DefaultExperiment decides)."""
    if plan.study.t_end is not None:
        return float(plan.study.t_end)
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    for v in plan.variants:
        t_end = tomllib.loads(v.assembly_toml).get("experiment", {}).get("t_end")
        if t_end is not None:
            return float(t_end)
    return None


def description(plan) -> str:
    """The study's description, ``{t_end}`` and ``{draws}`` replaced by the resolved flight
    length (s) and the number of draws flown (docs/sweep.md, The study file)."""
    t_end = resolved_t_end(plan)
    return (plan.study.description
            .replace("{t_end}", f"{t_end:g}" if t_end is not None else "the assembly's")
            .replace("{draws}", str(plan.study.n_draws)))


def _fmus_flown(plan) -> list[str]:
    """Each variant's FMU files, by name and content digest (docs/cosim.md, FMU look-up)."""
    lines = ["FMUs flown (file, sha256 of its bytes):", ""]
    for v in plan.variants:
        files = ", ".join(f"{comp} `{name}` ({sha[:12]})" for comp, name, sha in v.fmus)
        lines.append(f"- {v.name}: {files}")
    return lines + [""]


def rough_note(n_draws: int) -> list[str]:
    """The warning of a study of fewer than :data:`ROUGH_BELOW` draws (empty otherwise)."""
    if n_draws >= ROUGH_BELOW:
        return []
    return [f"**Rough statistics: {n_draws} draw(s).** Below {ROUGH_BELOW} draws the 5 % "
            "and 95 % percentiles are the extreme values or interpolations between the few "
            "largest and smallest, and the bootstrap intervals resample so few values that "
            "they are too narrow; read them as indications only, and fly more draws "
            "(`--runs N`, or the study's own `draws`) for figures to rely on.", ""]


def write_report(plan, rows, out: Path, info: dict) -> list[str]:
    """Write report.md and the box plots; returns the figure file names.

    Parameters
    ----------
    plan : orchestrator.study.sweep.plan.Plan
    rows : list of dict
        The final (sorted) rows.
    out : Path
    info : dict
        ``wall_s``, ``interrupted``, ``cancelled``; ``lost`` (runs that did not finish),
        ``lost_reasons`` (reason: count), ``resume`` (the command that flies them).
    """
    study = plan.study
    variants = [v.name for v in study.variants]
    metrics = list(study.metrics)
    draws = sorted({r["draw"] for r in rows if r["draw"] >= 0})
    failed = [r for r in rows if r["status"] != "ok"]
    lines = [f"# quadfmu sweep: {study.name}", ""]
    if study.description:
        lines += [description(plan), ""]
    t_end = resolved_t_end(plan)
    lines += [f"{len(rows)} runs ({len(draws)} of {study.n_draws} draws × {len(variants)} "
              f"variants{', plus the nominal flights' if study.nominal else ''}), "
              f"seed {study.seed}, t_end "
              f"{f'{t_end:g} s' if t_end is not None else 'of the FMUs'}; "
              f"{len(failed)} failed; wall time {info.get('wall_s', math.nan):.1f} s.", ""]
    ok_draws = {r["draw"] for r in rows if r["draw"] >= 0 and r["status"] == "ok"}
    lines += rough_note(len(ok_draws))
    lines += _fmus_flown(plan)
    if info.get("interrupted"):
        lines += [f"**Interrupted**: {info.get('cancelled', 0)} runs cancelled; the figures "
                  "below cover what finished.", ""]
    if info.get("lost"):
        why = "; ".join(f"{n} × {r}" for r, n in info.get("lost_reasons", {}).items())
        lines += [f"**Incomplete**: {info['lost']} runs were lost ({why or 'not flown'}); "
                  f"the figures below cover what finished. `{info.get('resume', '')}` flies "
                  "the rest.", ""]
    lines += ["## Percentiles per variant", "",
              "Angles and angular rates are in degrees (deg, deg/s) in this report and its "
              "box plots; runs.csv holds them in radians (rad, rad/s), the FMUs' units.", "",
              "| metric | unit | variant | 5 % | 50 % | 95 % | runs | failed |",
              "|---|---|---|---|---|---|---|---|"]
    for m in metrics:
        for v in variants:
            p5, p50, p95, n, nf = percentiles(rows, v, m)
            p5, p50, p95 = (_shown(m, x)[0] for x in (p5, p50, p95))
            lines.append(f"| {m} | {_unit(m)} | {v} | {_fmt(p5)} | {_fmt(p50)} | {_fmt(p95)} "
                         f"| {n} | {nf} |")
    lines.append("")
    if len(variants) > 1:
        lines += ["## Paired comparison", "",
                  "Per pair a vs b and metric: median of a - b over the common draws, its "
                  "bootstrap 95 % interval, and the fraction of draws each wins (smaller "
                  "is better).", "",
                  "| metric | unit | a | b | draws | median a - b | 95 % interval | a wins | "
                  "b wins |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for m in metrics:
            for i, a in enumerate(variants):
                for b in variants[i + 1:]:
                    c = paired(rows, a, b, m, study.seed)
                    med, lo, hi = (_shown(m, c[k])[0] for k in ("median", "lo", "hi"))
                    lines.append(f"| {m} | {_unit(m)} | {a} | {b} | {c['n']} | {_fmt(med)} | "
                                 f"[{_fmt(lo)}, {_fmt(hi)}] | {_fmt(c['a_wins'])} | "
                                 f"{_fmt(c['b_wins'])} |")
        lines.append("")
    _table2(plan, rows, lines)
    rank = metrics[0]
    cols = list(plan.columns)
    lines += [f"## Worst draws per variant (by {rank}; failed runs first)", "",
              f"Replay one: `quadfmu sweep --replay {_quoted(Path(out).resolve())} --run "
              "RUN_ID --out REPLAY_DIR` (a run id of the table).", "",
              "| variant | run_id | status | " + f"{rank} [{_unit(rank)}]" + " | "
              + " | ".join(cols) + " | reason |",
              "|---|---|---|---|" + "---|" * len(cols) + "---|"]
    for v in variants:
        mine = [r for r in rows if r["variant"] == v and r["draw"] >= 0]
        mine.sort(key=lambda r: (r["status"] == "ok",
                                 -(r[rank] if math.isfinite(r[rank]) else math.inf), r["draw"]))
        for r in mine[:WORST]:
            vals = " | ".join(_fmt(r.get(c)) for c in cols)
            lines.append(f"| {v} | `{r['run_id']}` | {r['status']} | "
                         f"{_fmt(_shown(rank, r[rank])[0])} | {vals} | "
                         f"{r['reason'][:120]} |")
    lines.append("")
    files = []
    lines += ["## Distributions", ""]
    for m in metrics:
        name = f"box_{m}.png"
        _boxplot(rows, variants, m, Path(out) / name)
        files.append(name)
        lines += [f"![{m}]({name})", ""]
    if failed:
        lines += ["## Failed runs", "", "| run_id | reason |", "|---|---|"]
        lines += [f"| `{r['run_id']}` | {r['reason'][:300]} |" for r in failed]
        lines.append("")
    atomic_write(Path(out) / "report.md", "\n".join(lines))
    return files
