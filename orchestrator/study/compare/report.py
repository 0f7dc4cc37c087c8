"""What ``quadfmu compare`` writes: the tables (CSV and Markdown), their notes and report.md.

:func:`write_table` writes rows as CSV (full precision) and Markdown; the notes explain
the baseline gains flown (:func:`gains_note`), where our ranking differs from the
paper's and why (:func:`ranking_notes`) and, for ``mass-20``, what the adaptive network
contributes (:func:`mass_notes`). Every file is written atomically.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write
from orchestrator.fmubuild.catalogue import BASELINES, by_key
from orchestrator.study.compare.options import (
    AXES,
    CONTROLLERS,
    PAPER_KEY,
    PLANT_MASS,
    STEADY_AFTER,
    CompareOptions,
    G,
)
from orchestrator.study.compare.tables import (
    ATT_COLUMNS,
    ATT_HEADERS,
    NOISE_COLUMNS,
    NOISE_HEADERS,
    TABLE2_COLUMNS,
    TABLE2_HEADERS,
    ranking,
)

# -- CSV and Markdown tables ------------------------------------------------------------


def _is_num(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _csv_cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if _is_num(v):
        return repr(float(v))
    return str(v)


def _md_cell(v, fmt: str) -> str:
    if v is None:
        return ""
    if isinstance(v, tuple):
        m, s = v
        if _is_num(m) and math.isnan(m):
            return "n/a"
        if s is None or (_is_num(s) and math.isnan(s)):
            return _md_cell(m, fmt)
        return f"{_md_cell(m, fmt)} ± {_md_cell(s, '.2g')}"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if _is_num(v):
        return "n/a" if math.isnan(v) else format(float(v), fmt)
    return str(v).replace("|", "\\|").replace("\n", " ")


def markdown_table(rows: Sequence[Mapping], columns: Sequence[str] | None = None,
                   fmt: str = ".5g", headers: Mapping | None = None) -> str:
    """A GitHub-flavoured Markdown table of ``rows`` (see :func:`write_table`)."""
    columns = list(columns) if columns is not None else _columns(rows)
    headers = headers or {}
    lines = ["| " + " | ".join(_md_cell(str(headers.get(c, c)), fmt) for c in columns) + " |",
             "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(_md_cell(r.get(c), fmt) for c in columns) + " |")
    return "\n".join(lines) + "\n"


def _columns(rows: Iterable[Mapping]) -> list[str]:
    cols: dict = {}
    for r in rows:
        for c in r:
            cols[c] = None
    return list(cols)


def write_table(rows: Sequence[Mapping], path_csv, path_md, columns: Sequence[str] | None = None,
                title: str | None = None, notes: Sequence[str] = (), fmt: str = ".5g",
                headers: Mapping | None = None) -> None:
    """Write rows as a CSV file and a Markdown file, atomically.

    Parameters
    ----------
    rows : sequence of mapping
        One mapping per row, column name to value. A value may be a number, a string,
        None (empty cell) or a ``(mean, sd)`` tuple: the CSV gets the columns ``name``
        and ``name_sd``, the Markdown one cell ``mean ± sd``.
    path_csv, path_md : str or PathLike
    columns : sequence of str, optional
        Column order (default: keys in first-seen order over the rows).
    title : str, optional
        Markdown heading (``# title``).
    notes : sequence of str
        Markdown paragraphs after the table.
    fmt : str
        Format spec of numbers in the Markdown (the CSV keeps full precision: ``repr``);
        the sd of a ``(mean, sd)`` cell is shown with two significant digits.
    headers : mapping, optional
        Markdown header text per column (default: the column name).

    Notes
    -----
    CSV cells: integers as such, floats by ``repr`` (NaN as ``nan``), None as empty,
    booleans as 0/1.
    """
    columns = list(columns) if columns is not None else _columns(rows)
    tuple_cols = {c for c in columns if any(isinstance(r.get(c), tuple) for r in rows)}
    csv_cols = []
    for c in columns:
        csv_cols.append(c)
        if c in tuple_cols:
            csv_cols.append(f"{c}_sd")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(csv_cols)
    for r in rows:
        cells = []
        for c in columns:
            v = r.get(c)
            if c in tuple_cols:
                m, s = v if isinstance(v, tuple) else (v, None)
                cells += [_csv_cell(m), _csv_cell(s)]
            else:
                cells.append(_csv_cell(v))
        w.writerow(cells)
    atomic_write(path_csv, buf.getvalue())
    md = []
    if title:
        md += [f"# {title}", ""]
    md.append(markdown_table(rows, columns, fmt, headers))
    for n in notes:
        md += [n, ""]
    atomic_write(path_md, "\n".join(md).rstrip("\n") + "\n")


# -- the notes --------------------------------------------------------------------------


def gains_note(g: Mapping) -> str:
    """A paragraph naming the baseline gains flown and how they were obtained."""
    parts = []
    for law in BASELINES:
        t = g["tuning"].get(law, {})
        how = t.get("choice", "not tuned")
        if how.startswith("placeholders kept"):
            how = "hand-picked placeholders, not beaten by the tuning"
        if "J_placeholder" in t:
            how += (f"; tuning-flight J {t['J_placeholder']:.4g} m with the placeholders, "
                    f"{t['J_tuned']:.4g} m with the best admissible gains")
        parts.append(f"{CONTROLLERS[law][0]} ({how}): "
                     + ", ".join(f"{k} = {v:.4g}" for k, v in g["flown"][law].items()))
    text = "Baseline gains flown (the FMUs' defaults): " + "; ".join(parts) + "."
    if g["stale"]:
        text += (f" **Warning:** the FMUs' defaults of {', '.join(g['stale'])} differ from "
                 "`baseline_gains.json`: rebuild the FMUs (`quadfmu build`).")
    return text


#: our Table 2 rows that the paper's ranking names
RANKED = {"asmc-paper": "proposed", **{k: by_key("position", k).title for k in BASELINES}}


def ranking_notes(rows: Sequence[Mapping], scenario: str, gains: Mapping | None = None
                  ) -> list[str]:
    """Paragraphs comparing our ranking with the paper's, with the likely reasons."""
    by = {r["key"]: r for r in rows}
    if not all(k in by for k in RANKED):
        return []
    lines, differ = _ranking_lines(by)
    head = ("**Ranking against the paper's Table 2** (the proposed controller is our ASMC "
            "with the `paper` preset, mean over seeds; smaller is better)"
            + (" — in this scenario the paper has no figures, its nominal order is shown:"
               if scenario != "nominal" else ":"))
    out = [head + "\n\n" + "\n".join(lines)]
    if not differ:
        out.append("Our ranking agrees with the paper's on every axis.")
    else:
        reasons = _ranking_reasons(by, scenario, gains)
        out.append(f"Our ranking differs from the paper's on "
                   f"{', '.join('e_' + a for a in differ)}. Likely reasons:\n\n"
                   + "\n".join(f"{i}. {r}" for i, r in enumerate(reasons, start=1)))
    out.append(_steady_note(by))
    out.append("Effort and chattering columns matter for the sliding-mode rows: a lower RMS "
               "bought with more torque activity is not a free win. Chattering is the total "
               "variation of the commanded torques per second; it is dominated by the "
               "attitude loop's sign term, common to all rows.")
    return out


def _ranking_lines(by: Mapping) -> tuple[list[str], list[str]]:
    """Per axis, the paper's order and ours; the axes where they differ."""
    from orchestrator.study.report import PAPER_TABLE2

    lines, differ = [], []
    for a in AXES:
        ours = {RANKED[k]: by[k][f"rms_e{a}"][0] for k in RANKED}
        paper = {RANKED[k]: PAPER_TABLE2[PAPER_KEY[k]][f"rms_e{a}"] for k in RANKED}
        ro, rp = ranking(ours), ranking(paper)
        same = ro == rp
        if not same:
            differ.append(a)
        lines.append(f"- e_{a}: paper {' < '.join(rp)}; ours {' < '.join(ro)}"
                     + (" (same order)." if same else " (**differs**)."))
    return lines, differ


def _ranking_reasons(by: Mapping, scenario: str, gains: Mapping | None) -> list[str]:
    """The likely reasons why our ranking differs from the paper's."""
    from orchestrator.study.report import PAPER_TABLE2

    prop = by["asmc-paper"]
    reasons = []
    beaten = {a: [RANKED[k] for k in BASELINES
                  if by[k][f"rms_e{a}"][0] < prop[f"rms_e{a}"][0]] for a in AXES}
    beaten = {a: v for a, v in beaten.items() if v}
    if beaten:
        reasons.append(_baselines_reason(beaten, scenario, gains))
    fh = prop.get("fhat_max_abs", (math.nan, None))[0]
    reasons.append(
        "The `paper` preset's RBF network is inert (docs/controllers.md, Presets: ΣΦ ≈ 3e-4 "
        f"along the circle; here max |F̂| after 1 s = {fh:.2g} m/s²), so the proposed "
        "controller is the constrained SMC with the paper's gains: its x–y loop is moderate "
        "(σ = 2.8/1.8, a1·a2 = 2.5, about kp = σ·a1·a2 ≈ 7/4.5 s⁻², kd = σ + a1·a2 ≈ "
        "5.3/4.3 s⁻¹) and has no integral action; its z loop is strong (a1_z = 20.5).")
    act = by.get("asmc-active")
    if act is not None:
        change = ", ".join(
            f"e_{a} {100 * (act[f'rms_e{a}'][0] / prop[f'rms_e{a}'][0] - 1):+.1f} %"
            for a in AXES)
        reasons.append(f"With a working network (the `active` preset) the proposed row "
                       f"changes by {change} against `paper`.")
    if scenario == "nominal":
        ratios = [by[k][f"rms_e{a}"][0] / PAPER_TABLE2[PAPER_KEY[k]][f"rms_e{a}"]
                  for k in RANKED for a in AXES]
        reasons.append(
            f"Our RMS errors are {min(ratios):.2g}–{max(ratios):.2g} times the paper's "
            "(the prototype's in docs/experiments.md#in-process-prototype were also far "
            "below them): the paper's runs differ from ours in ways it does not state (plant "
            "details, disturbance, discretisation, its baselines' gains), so its ranking is "
            "a ranking of those runs, not a property of the control laws alone.")
    return reasons


def _baselines_reason(beaten: Mapping, scenario: str, gains: Mapping | None) -> str:
    """Which baselines beat the proposed controller, and how they were tuned."""
    how = ""
    if gains is not None:
        tuned = [RANKED[k] for k in BASELINES
                 if gains["tuning"].get(k, {}).get("choice") == "tuned"]
        kept = [RANKED[k] for k in BASELINES if RANKED[k] not in tuned]
        how = (f" ({', '.join(tuned) or 'none'} tuned"
               + (f"; {', '.join(kept)} kept the hand-picked placeholders, which no "
                  "admissible gain set beat" if kept else "") + ")")
    return ("Baselines beat the proposed controller ("
            + "; ".join(f"e_{a}: {', '.join(v)}" for a, v in beaten.items())
            + "). Our baselines went through one documented procedure "
            f"(`quadfmu tune-baselines`, on the upward spiral, not on this circle){how}; "
            "the paper's gains for them are unknown. "
            + ("A well-tuned linear law with gravity feed-forward, on a nominal model that "
               "is exact but for drag and d1, is hard to beat on a smooth reference."
               if scenario == "nominal" else
               "The integral action of the PID and the high switching gain of the tuned "
               "SMC absorb the mass error (see below), where the `paper` network learns "
               "nothing."))


def _steady_note(by: Mapping) -> str:
    """The 0–100 s RMS is dominated by the climb: the ranking after it."""
    steady = []
    for a in AXES:
        vals = {RANKED[k]: by[k][f"rms_e{a}_steady"][0] for k in RANKED
                if f"rms_e{a}_steady" in by[k]}
        if len(vals) == len(RANKED):
            steady.append(f"e_{a} {' < '.join(ranking(vals))}")
    return (f"The RMS over 0–100 s (the paper's metric) is dominated by the first seconds: "
            f"the climb from z = 0.45 m to the circle's start at 1 m and the x–y transient "
            f"it excites. The columns “t ≥ {STEADY_AFTER:g} s” give the tracking error "
            "after it" + (f"; ranked on them: {'; '.join(steady)}." if steady else "."))


def mass_notes(rows: Sequence[Mapping], m_nom: float) -> list[str]:
    """What the adaptive network contributes when the controllers under-estimate the mass."""
    by = {r["key"]: r for r in rows}
    need = G * (PLANT_MASS / m_nom - 1.0)
    out = [f"With m_nom = {m_nom:g} kg for m = {PLANT_MASS:g} kg, hover needs an extra "
           f"g·(m/m_nom − 1) = {need:.3g} m/s² that the nominal model does not give: the PID's "
           "integrator can supply it, BS and SMC cannot (a steady z error remains, or is "
           "pushed down by the switching gain), and the ASMC must learn it in F̂_z."]
    act, off = by.get("asmc-active"), by.get("asmc-active-noadapt")
    if act is not None and "fhat_z_tail_mean" in act:
        fz = act["fhat_z_tail_mean"][0]
        share = 100 * fz / need
        out.append(f"ASMC `active` learned F̂_z = {fz:.3g} m/s² (mean over the last 20 s, "
                   f"{share:.0f} % of the need"
                   + ("; the tanh term carries the rest)." if share < 97 else ")."))
    if act is not None and off is not None:
        ch = ", ".join(f"e_{a} {off[f'rms_e{a}'][0]:.4g} → {act[f'rms_e{a}'][0]:.4g} m"
                       for a in AXES)
        out.append(f"The network's contribution (adaptation off → on, preset `active`): {ch}.")
    return out


# -- the files ------------------------------------------------------------------------


def table2_notes(rows: Sequence[Mapping], gains: Mapping, options: CompareOptions) -> list[str]:
    """The paragraphs under Table 2: the scenario, the gains flown, the ranking."""
    scenario = (f"Scenario **{options.scenario}**"
                + (f" (every position controller believes m_nom = {options.m_nom_believed:g} "
                   f"kg, the plant has {PLANT_MASS:g} kg)" if options.scenario == "mass-20"
                   else ""))
    return [
        scenario + ": the assembly's circle, paper initial state and d1, MFISMC attitude "
        "loop for every row, Gauss–Seidel, 1 ms. ASMC rows: mean ± sd over RBF seeds "
        f"0…{options.seeds - 1}. Baselines: their FMUs' default parameters, the gains of "
        "`src/controller_fmu/data/baseline_gains.json` (`quadfmu tune-baselines`). The "
        "paper's columns are its Table 2 (nominal case).",
        gains_note(gains),
        *ranking_notes(rows, options.scenario, gains),
        *(mass_notes(rows, options.m_nom_believed) if options.scenario == "mass-20" else ()),
    ]


def write_tables(out: Path, rows: Sequence[Mapping], att_rows: Sequence[Mapping],
                 noise_rows: Sequence[Mapping] | None, gains: Mapping,
                 options: CompareOptions) -> None:
    """table2.csv/.md, attitude.csv/.md and, with ``--noise``, noise.csv/.md."""
    write_table(rows, out / "table2.csv", out / "table2.md", TABLE2_COLUMNS,
                title=f"Table 2: RMS position errors, effort and chattering ({options.scenario})",
                notes=table2_notes(rows, gains, options), headers=TABLE2_HEADERS)
    write_table(att_rows, out / "attitude.csv", out / "attitude.md", ATT_COLUMNS,
                title="Attitude comparison (Figs. 5–6): MFISMC vs attitude PID, ASMC position "
                      "loop",
                notes=[f"Errors against the raw set-points (docs/experiments.md, Attitude "
                       f"errors). Settling: time after which |e| stays within "
                       f"max({options.settle_frac:g}·|e(0)|, "
                       f"{math.degrees(options.settle_floor):.3g}°); n/a = never within the "
                       f"band until the end. Steady state: mean |e| and max |e| over the last "
                       f"{options.ss_window:g} s. Overshoot: largest excursion past zero "
                       "opposite to e(0). The paper: MFISMC null steady-state error in "
                       "about 1 s, PID about 21 s and a remaining ψ error."],
                headers=ATT_HEADERS)
    if noise_rows is None:
        return
    write_table(noise_rows, out / "noise.csv", out / "noise.md", NOISE_COLUMNS,
                title=f"Measurement noise (Fig. 7): attitude noise std "
                      f"{options.noise_std:g} rad (variance {options.noise_std ** 2:.2g} "
                      "rad²)",
                notes=["True attitude against the raw set-points; the controllers read "
                       "the noisy measurement. The paper: PID φ overshoot up to 15°, θ "
                       "error 1.3°; MFISMC θ error 0.8°, no overshoot."],
                headers=NOISE_HEADERS)


def write_report(out: Path, s: Mapping) -> None:
    """report.md: the tables' Markdown one level down, then the figures."""
    o = s["options"]
    lines = [f"# quadfmu compare ({o['scenario']}{', noise' if o['noise'] else ''})", "",
             f"{len(s['runs'])} flights, wall time {s['wall_time_s']:.0f} s "
             f"(parallel processes; per flight "
             f"{np.mean([r['wall_s'] for r in s['runs']]):.1f} s on average).", ""]
    for name in ("table2.md", "attitude.md") + (("noise.md",) if o["noise"] else ()):
        text = (out / name).read_text(encoding="utf-8")
        lines += ["#" + text if text.startswith("# ") else text, ""]
    lines += [f"![{f}]({f})\n" for f in s["files"]]
    atomic_write(out / "report.md", "\n".join(lines))
