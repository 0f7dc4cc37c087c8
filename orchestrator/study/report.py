"""Figures (PNG) and Markdown reports beside the CSV data."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_save_figure, atomic_write, atomic_write_json
from orchestrator.study import metrics as mt

# The paper's Table 2 (RMS over 0-100 s, m)
PAPER_TABLE2 = {
    "proposed": {"rms_ex": 0.02491, "rms_ey": 0.01759, "rms_ez": 0.06690},
    "pid": {"rms_ex": 0.03522, "rms_ey": 0.05027, "rms_ez": 0.14620},
    "bs": {"rms_ex": 0.03105, "rms_ey": 0.03402, "rms_ez": 0.18530},
    "smc": {"rms_ex": 0.03095, "rms_ey": 0.02819, "rms_ez": 0.07410},
}


def pyplot():
    """matplotlib's pyplot on the file-only Agg backend, as every figure of the studies uses it.

    Legends go to the upper right: matplotlib's default ("best") searches the position over
    every plotted point, which took 10 of the 13 s of the paper's 100 s report.
    """
    import matplotlib

    matplotlib.use("Agg")
    matplotlib.rcParams["legend.loc"] = "upper right"
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path, dpi: int = 110) -> None:
    """Save a figure atomically, close it, and free it now.

    A closed figure is a web of reference cycles that waits for the cyclic garbage
    collector; a report of several figures of long records then held them all (about
    10 MB each, measured), so every figure is collected as soon as it is written.
    """
    import gc

    atomic_save_figure(fig, path, dpi=dpi)
    pyplot().close(fig)
    gc.collect()


def write_json(obj, path: Path) -> None:
    """``obj`` as JSON (indent 2, sorted keys), atomically, with the project's encoder."""
    atomic_write_json(path, obj)


def _has(rec, *cols):
    return all(c in rec.dtype.names for c in cols)


#: Points a curve of a figure keeps at most: an envelope of this many bins, each giving
#: its lowest and highest point, in time order. A figure is 880 pixels wide, so the
#: envelope draws what every row would (no peak is lost), while matplotlib's copies and
#: caches of 45 curves of 100,000 rows each (the signals figure of a 300 s run) took
#: 300 MB (docs/cosim.md, Streaming and memory).
PLOT_BINS = 2000


def envelope(n: int, y, bins: int = PLOT_BINS) -> np.ndarray:
    """The indices of the rows of ``y`` (length ``n``) that a figure draws.

    Every row when ``n <= 2 * bins``; otherwise, for each of ``bins`` runs of equal
    length, the row of its minimum and the row of its maximum (NaN counts as both), then
    the rows left over at the end, all in increasing order.
    """
    if n <= 2 * bins:
        return np.arange(n)
    y = np.asarray(y, dtype=float)
    k = n // bins
    blocks = y[:bins * k].reshape(bins, k)
    base = np.arange(bins) * k
    lo = base + np.argmin(blocks, axis=1)
    hi = base + np.argmax(blocks, axis=1)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    return np.concatenate([np.column_stack([first, second]).ravel(),
                           np.arange(bins * k, n)])


def thin(n: int, points: int = 2 * PLOT_BINS) -> np.ndarray:
    """Every k-th of ``n`` rows and the last one: at most about ``points`` rows (a path in
    space, where an envelope of one coordinate means nothing)."""
    rows = np.arange(0, n, max(1, -(-n // points)))
    return rows if n == 0 or rows[-1] == n - 1 else np.append(rows, n - 1)


def plot_path(rec, path: Path, roles=mt.DEFAULT_ROLES):
    plt = pyplot()
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    tr, pl = roles.trajectory, roles.plant
    sub = rec[thin(len(rec))]
    if _has(rec, f"{tr}.xd"):
        ax.plot(sub[f"{tr}.xd"], sub[f"{tr}.yd"], sub[f"{tr}.zd"], "k--", lw=1, label="reference")
    ax.plot(sub[f"{pl}.x"], sub[f"{pl}.y"], sub[f"{pl}.z"], "C0", lw=1.2, label="flown")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


#: Legend entries a panel holds inside itself; more go in columns beside it.
_LEGEND_ROWS = 8


def plot_series(t, series: dict, path: Path, ylabel: str, title: str, sharex=True):
    """One panel per key of ``series``; each value is {label: array}.

    A curve longer than ``2 * PLOT_BINS`` points is drawn through its :func:`envelope`.
    A panel of more than ``_LEGEND_ROWS`` curves has its legend in columns to the right
    of the panels (inside, it would cover the curves and run past the panel).
    """
    plt = pyplot()
    t = np.asarray(t)
    n = len(series)
    widest = max((len(c) for c in series.values()), default=0)
    columns = -(-widest // _LEGEND_ROWS) if widest > _LEGEND_ROWS else 0
    fig, axes = plt.subplots(n, 1, figsize=(8 + 1.0 * columns, 1.9 * n + 0.6),
                             sharex=sharex, squeeze=False)
    for ax, (name, curves) in zip(axes[:, 0], series.items(), strict=True):
        for label, y in curves.items():
            style = "k--" if "reference" in label or "set-point" in label else "-"
            rows = envelope(len(t), y)
            ax.plot(t[rows], np.asarray(y)[rows], style, lw=1, label=label)
        ax.set_ylabel(f"{name} {ylabel}".strip())
        ax.grid(alpha=0.3)
        if len(curves) > _LEGEND_ROWS:
            ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                      borderaxespad=0.0, ncol=-(-len(curves) // _LEGEND_ROWS),
                      handlelength=1.2, columnspacing=0.8)
        elif len(curves) > 1:
            ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].set_title(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


#: The quadrotor metrics of ``simulate``: group -> (roles it needs, columns it needs).
METRIC_GROUPS = {
    "position errors (rms_e*, max_abs_e*)": (
        ("trajectory", "plant"),
        lambda r: [f"{r.trajectory}.{a}d" for a in mt.AXES] + [f"{r.plant}.{a}" for a in mt.AXES]),
    "attitude errors (mae_e*, max_abs_e*_after_2s)": (
        ("trajectory", "position", "plant"),
        lambda r: [f"{r.position}.phid", f"{r.position}.thetad", f"{r.trajectory}.psid",
                   f"{r.trajectory}.dpsid"] + [f"{r.plant}.{a}" for a in (*mt.ANGLES, *mt.RATES)]),
    "control effort (effort_M, saturated_steps*)": (
        ("plant",),
        lambda r: [f"{r.plant}.M{a}_act" for a in mt.AXES] + [f"{r.plant}.saturated"]),
    "chattering (chattering_M)": (
        ("attitude",), lambda r: [f"{r.attitude}.M{a}" for a in mt.AXES]),
}
_POSITION = next(iter(METRIC_GROUPS))


@dataclass(frozen=True)
class MetricsPlan:
    """Which quadrotor metrics a ``simulate`` run can give, decided before the run.

    Attributes
    ----------
    roles : Roles
        The components that play each role (by the assembly's ``role`` tags).
    groups : tuple of str
        The metric groups the assembly and its record allow (keys of METRIC_GROUPS).
    left_out : tuple of (str, str)
        The other groups, each with the reason.
    """

    roles: mt.Roles
    groups: tuple[str, ...]
    left_out: tuple[tuple[str, str], ...]


def metrics_plan(checked) -> MetricsPlan:
    """Decide, from a checked assembly (its roles and record columns), which metrics a
    run will give; the position errors come first (the others are computed with them)."""
    found = {role: next((c.name for c in checked.assembly.by_role(role)), None)
             for role in ("trajectory", "position", "attitude", "plant")}
    roles = mt.Roles(**{k: v or k for k, v in found.items()})
    columns = {f"{c}.{o}" for c, o in checked.columns}
    groups, left_out = [], []
    for group, (needs_roles, needs_columns) in METRIC_GROUPS.items():
        absent = [r for r in needs_roles if found[r] is None]
        missing = [c for c in needs_columns(roles) if c not in columns]
        if absent:
            left_out.append((group, "the assembly has no component of role "
                             + ", ".join(repr(r) for r in absent)))
        elif missing:
            shown = ", ".join(missing[:4]) + (" ..." if len(missing) > 4 else "")
            left_out.append((group, f"the record has no column {shown}"))
        elif group != _POSITION and _POSITION not in groups:
            left_out.append((group, "computed only with the position errors"))
        else:
            groups.append(group)
    return MetricsPlan(roles, tuple(groups), tuple(left_out))


def plot_signals(rec, path: Path) -> bool:
    """One panel per component with every numeric recorded signal of it; False if none."""
    names = [n for n in rec.dtype.names[1:] if rec.dtype[n].kind in "fiub"]
    comps: dict[str, list[str]] = {}
    for name in names:
        comps.setdefault(name.partition(".")[0], []).append(name)
    if not comps:
        return False
    t = np.asarray(rec["time"])
    series = {c: {n.partition(".")[2]: np.asarray(rec[n], dtype=float) for n in cols}
              for c, cols in comps.items()}
    plot_series(t, series, path, "", "Recorded signals")
    return True


def simulate_figures(rec, out: Path, roles=mt.DEFAULT_ROLES, groups=None) -> list[str]:
    """The figures of one run; returns the file names written.

    ``groups`` (from :func:`metrics_plan`) limits the quadrotor figures to what the
    record holds; None: decide from the record's columns.
    """
    t = np.asarray(rec["time"])
    files = []
    if plot_signals(rec, out / "signals.png"):
        files.append("signals.png")
    pl = roles.plant
    if _has(rec, f"{pl}.x", f"{pl}.y", f"{pl}.z"):
        plot_path(rec, out / "path3d.png", roles)
        files.append("path3d.png")
    allowed = set(METRIC_GROUPS if groups is None else groups)
    if _POSITION in allowed and _has(rec, *METRIC_GROUPS[_POSITION][1](roles)):
        pe = mt.position_errors(rec, roles)
        plot_series(t, {f"e_{a}": {"": pe[a]} for a in mt.AXES}, out / "position_errors.png",
                    "[m]", "Position errors (Fig. 3)")
        files.append("position_errors.png")
    attitude = list(METRIC_GROUPS)[1]
    if attitude in allowed and _has(rec, *METRIC_GROUPS[attitude][1](roles)):
        sp = mt.attitude_setpoints(rec, roles)
        plot_series(
            t,
            {a: {"set-point": np.degrees(sp[a]), "flown": np.degrees(rec[f"{pl}.{a}"])}
             for a in mt.ANGLES},
            out / "euler_angles.png", "[deg]", "Euler angles and set-points (Fig. 5)")
        ae = mt.attitude_errors(rec, roles)
        plot_series(t, {f"e_{a}": {"": np.degrees(ae[a])} for a in mt.ANGLES},
                    out / "attitude_errors.png", "[deg]", "Attitude errors (Fig. 6)")
        files += ["euler_angles.png", "attitude_errors.png"]
    actuation = [f"{pl}.T_act", *(f"{pl}.M{a}_act" for a in mt.AXES),
                 *(f"{pl}.w{i}" for i in range(1, 5))]
    if _has(rec, *actuation):
        plot_series(
            t,
            {
                "T": {"applied": rec[f"{pl}.T_act"]},
                "M": {f"M{a}": rec[f"{pl}.M{a}_act"] for a in mt.AXES},
                "w": {f"w{i}": rec[f"{pl}.w{i}"] for i in range(1, 5)},
            },
            out / "actuation.png", "", "Thrust [N], torques [N m], rotor speeds [rad/s]")
        files.append("actuation.png")
    return files


def _metrics(rec, plan: MetricsPlan | None, roles) -> dict:
    if len(rec) < 2:
        return {}
    if plan is None:  # decide from the record (callers that made no plan)
        return mt.compute(rec, roles) if _has(rec, f"{roles.plant}.x") else {}
    if _POSITION not in plan.groups:
        t = np.asarray(rec["time"], dtype=float)
        return {"t_end": float(t[-1]), "n_rows": int(t.size)}
    return mt.compute(rec, plan.roles)


def _summary_lines(m: dict, info: dict, plan: MetricsPlan | None) -> list[str]:
    lines = []
    if info.get("interrupted"):
        lines += [f"**The run was interrupted** ({info['interrupted']}); the record, the "
                  "metrics and the figures cover the part flown.", ""]
    if info.get("report_every_nth_row"):
        lines += [f"Metrics and figures are computed on every "
                  f"{info['report_every_nth_row']}th row (a long run; result.csv holds "
                  "every row).", ""]
    if info.get("failed"):
        lines += [f"**The run failed:** {info['failed']}", ""]
    if info.get("ended_by"):
        lines += [f"**{info['ended_by']} ended the simulation** at t = {info['ended_at']!r} s "
                  f"(fmi2Terminated); the record stops there.", ""]
    if info.get("warnings"):
        lines += [f"{info['warnings']} fmi2Warning(s) returned; the run went on:", ""]
        lines += [f"- {w}" for w in info.get("warning_messages", [])[:20]] + [""]
    if plan is not None and plan.left_out:
        lines += ["Metrics left out:", ""]
        lines += [f"- {group}: {reason}" for group, reason in plan.left_out] + [""]
    return lines


def simulate_report(rec, out: Path, info: dict, roles=mt.DEFAULT_ROLES,
                    plan: MetricsPlan | None = None) -> dict:
    """metrics.json, figures and report.md for one simulate run.

    Parameters
    ----------
    rec : numpy.ndarray
        The record.
    out : Path
    info : dict
        Run facts written into metrics.json (None values skipped) and the report.
    roles : Roles
        Used when no ``plan`` is given.
    plan : MetricsPlan, optional
        What :func:`metrics_plan` decided before the run.
    """
    out = Path(out)
    roles = plan.roles if plan is not None else roles
    m = _metrics(rec, plan, roles)
    shown = {k: v for k, v in info.items() if v is not None and k != "warning_messages"}
    m.update(shown)
    if plan is not None and plan.left_out:
        m["metrics_left_out"] = {group: reason for group, reason in plan.left_out}
    write_json(m, out / "metrics.json")
    groups = plan.groups if plan is not None else None
    files = simulate_figures(rec, out, roles, groups) if len(rec) > 1 else []
    lines = [f"# quadfmu simulate: {Path(str(info.get('assembly', ''))).name}", ""]
    n_rows = info.get("n_rows_written", len(rec))
    lines += [f"Run of {float(rec['time'][-1]) if len(rec) else 0.0:g} s, {n_rows} rows, "
              f"{len(rec.dtype.names) - 1} recorded signals; wall time "
              f"{info.get('wall_time_s', 0):.1f} s.", ""]
    lines += _summary_lines(m, info, plan)
    if "rms_ex" in m:
        p = PAPER_TABLE2["proposed"]
        lines += [
            "| RMS error | this run [m] | paper, proposed (Table 2) [m] |",
            "|---|---|---|",
        ]
        for a in mt.AXES:
            lines.append(f"| e_{a} | {m[f'rms_e{a}']:.5f} | {p[f'rms_e{a}']:.5f} |")
        lines += ["", "The paper's figures are over 0-100 s; compare like with like.", ""]
        extra = [k for k in sorted(m) if k.startswith(("max_abs_e", "mae_", "effort", "chatter",
                                                         "saturated"))]
        if extra:
            lines += ["| metric | value |", "|---|---|"]
            lines += [f"| {k} | {m[k]:.6g} |" for k in extra]
            lines.append("")
    for f in files:
        lines += [f"![{f}]({f})", ""]
    atomic_write(out / "report.md", "\n".join(lines))
    return m
