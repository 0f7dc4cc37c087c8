"""Figures (PNG) and Markdown reports beside the CSV data."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_save_figure, atomic_write, atomic_write_json
from orchestrator.fmubuild.catalogue import BASELINES, by_key, of_role, table2_row
from orchestrator.study import metrics as mt

# The paper's Table 2 (RMS over 0-100 s, m)
PAPER_TABLE2 = {
    "proposed": {"rms_ex": 0.02491, "rms_ey": 0.01759, "rms_ez": 0.06690},
    "pid": {"rms_ex": 0.03522, "rms_ey": 0.05027, "rms_ez": 0.14620},
    "bs": {"rms_ex": 0.03105, "rms_ey": 0.03402, "rms_ez": 0.18530},
    "smc": {"rms_ex": 0.03095, "rms_ey": 0.02819, "rms_ez": 0.07410},
}
#: How report.md names each row of Table 2.
PAPER_ROW_TITLES = {"proposed": "proposed", **{k: by_key("position", k).title for k in BASELINES}}
#: The row of Table 2 that a (position FMU, attitude FMU) pair flew: the paper flies every
#: position controller with the MFISMC attitude loop (docs/experiments.md, Comparison); no
#: other pair has a row.
PAPER_ROW_OF = {(p.name, a.name): row for p in of_role("position") for a in of_role("attitude")
                if (row := table2_row(p.name, a.name)) is not None}
#: The paper's scenario, which Table 2 is over: 0 <= t <= 100 s (docs/experiments.md,
#: The paper's Table 2); the trajectory and the plant at their defaults (the circle, the
#: paper's initial state and d1, noise off), nothing on the disturbance inputs,
#: Gauss-Seidel (the Simulink diagram).
PAPER_T_START, PAPER_T_END = 0.0, 100.0

#: Units shown to people: angles in degrees (report.md and every figure); the data files
#: (result.csv, metrics.json) keep the FMUs' SI units, radians included.
FOR_PEOPLE = {"rad": ("deg", 180.0 / math.pi), "rad/s": ("deg/s", 180.0 / math.pi),
              "rad/s2": ("deg/s2", 180.0 / math.pi)}
#: Outputs in rad/s that are no attitude rate: the plant's rotor speeds stay in rad/s.
ROTOR_SPEEDS = ("w1", "w2", "w3", "w4")
#: The sentence report.md states the angle units with.
ANGLE_UNITS_NOTE = ("Angles and angular rates are in degrees (deg, deg/s) in this report "
                    "and its figures; result.csv and metrics.json hold them in radians "
                    "(rad, rad/s), the FMUs' units. Rotor speeds stay in rad/s.")


def for_people(value, unit: str | None, name: str = ""):
    """``(value, unit)`` as report.md and the figures show them (:data:`FOR_PEOPLE`).

    ``name`` is the variable's name: the plant's rotor speeds (:data:`ROTOR_SPEEDS`) keep
    rad/s. ``value`` may be a float or an array.
    """
    unit = unit or ""
    if unit in FOR_PEOPLE and name.rpartition(".")[2] not in ROTOR_SPEEDS:
        shown, factor = FOR_PEOPLE[unit]
        return value * factor, shown
    return value, unit


def metric_unit(key: str) -> str:
    """The SI unit of a metric of :func:`orchestrator.study.metrics.compute` (or of the run
    facts beside it) as metrics.json holds it; ``""`` when it has none."""
    angle = ("phi", "theta", "psi")
    if key.startswith(("rms_e", "max_abs_e")):
        name = key.removeprefix("rms_e").removeprefix("max_abs_e").split("_after_")[0]
        return "rad" if name in angle else "m"
    if key.startswith("mae_e"):
        return "rad" if key[5:] in angle else "rad/s"
    return {"effort_M": "N.m.s", "effort_T": "N.s", "chattering_M": "N.m/s",
            "saturated_steps": "steps", "saturated_steps_after_1s": "steps",
            "t_end": "s", "wall_time_s": "s", "n_rows": "rows",
            "n_rows_written": "rows"}.get(key, "")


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


def plot_path(rec, path: Path, roles=mt.DEFAULT_ROLES, flown: str = ""):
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
    ax.set_title(_title("Flown path", flown), fontsize=9)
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
    controllers: tuple[Controller, ...] = ()
    paper_row: str | None = None
    no_paper_row: str = "the controllers that flew are not known"
    units: dict = field(default_factory=dict)

    @property
    def flown(self) -> str:
        """The controllers that flew, for titles: ``PositionPID (pid) + AttitudeMFISMC ...``."""
        return " + ".join(c.label for c in self.controllers) or "no position or attitude " \
            "controller"


@dataclass(frozen=True)
class Controller:
    """A controller that flew, as report.md, metrics.json and the figure titles name it.

    Attributes
    ----------
    role : str
        ``position`` or ``attitude``.
    component : str
        The assembly's component name.
    fmu : str
        The FMU's model name (``PositionPID``).
    file : str
        The FMU's file name.
    key : str or None
        Its ``--position`` / ``--attitude`` key when it is one of ours, else None.
    preset : str or None
        The RBF preset (``paper``, ``active``) of an FMU that has one, else None.
    """

    role: str
    component: str
    fmu: str
    file: str
    key: str | None = None
    preset: str | None = None

    @property
    def label(self) -> str:
        extra = [self.key or self.file]
        if self.preset is not None:
            extra.append(f"preset {self.preset}")
        return f"{self.fmu} ({', '.join(extra)})"

    def as_json(self) -> dict:
        return {"component": self.component, "fmu": self.fmu, "file": self.file,
                "key": self.key, "preset": self.preset}


def _value(checked, comp: str, name: str):
    """The start value a component flies with: the assembly's (or ``--set``'s), else the
    FMU's declared one (None if the FMU has no such variable)."""
    given = checked.parameters[comp]
    if name in given:
        return given[name]
    var = checked.infos[comp].variables.get(name)
    return None if var is None else var.start


def _changed(checked, comp: str) -> list[str]:
    """The parameters of ``comp`` set to something else than the FMU's declared start."""
    out = []
    variables = checked.infos[comp].variables
    for name, value in checked.parameters[comp].items():
        var = variables.get(name)
        if var is None or var.start is None:
            out.append(name)
            continue
        try:
            same = float(value) == float(var.start)
        except (TypeError, ValueError):
            same = str(value) == str(var.start)
        if not same:
            out.append(name)
    return out


#: The names of PositionASMC's ``preset`` values (docs/controllers.md, Presets): a copy of
#: ``controller_fmu.laws.rbf.PRESETS``, which this process must not import (docs/tools.md,
#: Shared interpreter); tests/cli/test_reports_say_what_flew.py checks they agree.
ASMC_PRESETS = {0: "paper", 1: "active"}


def controllers_of(checked) -> tuple[Controller, ...]:
    """The position and attitude controllers of a checked assembly (by role tags)."""
    from orchestrator.fmubuild.catalogue import FMUS

    keys = {s.name: s.key for s in FMUS if s.key}
    out = []
    for role in ("position", "attitude"):
        for comp in checked.assembly.by_role(role):
            info = checked.infos[comp.name]
            preset = None
            if "preset" in info.variables and info.model_name in keys:
                number = int(float(_value(checked, comp.name, "preset")))
                preset = ASMC_PRESETS.get(number, str(number))
            out.append(Controller(role, comp.name, info.model_name, Path(info.path).name,
                                  keys.get(info.model_name), preset))
    return tuple(out)


def paper_row(checked, roles: mt.Roles, controllers) -> tuple[str | None, str]:
    """The row of the paper's Table 2 this run compares with, or None and why there is none.

    The row is the paper's for the (position, attitude) pair that flew
    (:data:`PAPER_ROW_OF`), and only over the paper's scenario (:data:`PAPER_T_END`).
    """
    by_role = {c.role: c for c in controllers}
    if "position" not in by_role or "attitude" not in by_role:
        return None, "the assembly has no position and attitude controller"
    pair = (by_role["position"].fmu, by_role["attitude"].fmu)
    row = PAPER_ROW_OF.get(pair)
    if row is None:
        return None, (f"the paper's Table 2 has no row for {pair[0]} with {pair[1]} (it "
                      "flies PositionASMC, PID, BS and SMC, each with AttitudeMFISMC)")
    why = []
    t_end = checked.t_start + checked.n_steps * checked.step
    if checked.t_start != PAPER_T_START or not math.isclose(t_end, PAPER_T_END,
                                                            rel_tol=1e-9):
        why.append(f"it runs {checked.t_start:g} to {t_end:g} s, Table 2 is over "
                   f"{PAPER_T_START:g} to {PAPER_T_END:g} s")
    if checked.ordering != "gauss-seidel":
        why.append(f"it runs {checked.ordering}, the paper's diagram is Gauss-Seidel")
    names = checked.assembly.component_names
    traj, plant = roles.trajectory, roles.plant
    if traj in names:
        if checked.infos[traj].model_name != "Trajectory":
            why.append(f"its trajectory is {checked.infos[traj].model_name}, not the "
                       "paper's circle")
        elif _changed(checked, traj):
            why.append("its trajectory is not the paper's circle ("
                       + ", ".join(f"{traj}.{n}" for n in _changed(checked, traj)) + " set)")
    if plant in names:
        changed = _changed(checked, plant)
        noise = [n for n in changed if n.startswith("noise_std")]
        other = [n for n in changed if n not in noise]
        if noise:
            why.append("measurement noise is on (" + ", ".join(
                f"{plant}.{n} = {_value(checked, plant, n)!r}" for n in noise)
                + "); Table 2 is without noise")
        if other:
            why.append("the plant is not the paper's (" + ", ".join(
                f"{plant}.{n}" for n in other) + " set)")
        pushed = [i for i, _, _ in checked.sources.get(plant, ()) if i.startswith(("Fd_",
                                                                                   "Md_"))]
        if pushed:
            why.append("external disturbances are connected (" + ", ".join(
                f"{plant}.{i}" for i in pushed) + ")")
    if why:
        return None, f"the scenario is not the paper's: {'; '.join(why)}"
    return row, ""


def units_of(checked) -> dict:
    """``{"component.output": unit}`` of every recorded column (``""``: none declared)."""
    return {f"{c}.{o}": (checked.infos[c].variables[o].unit or "") for c, o in checked.columns}


def metrics_plan(checked) -> MetricsPlan:
    """Decide, from a checked assembly (its roles and record columns), which metrics a
    run will give; the position errors come first (the others are computed with them).
    The plan also names the controllers that fly, the paper's row to compare with (or why
    there is none) and the unit of every recorded column."""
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
    controllers = controllers_of(checked)
    row, why_not = paper_row(checked, roles, controllers)
    return MetricsPlan(roles, tuple(groups), tuple(left_out), controllers, row, why_not,
                       units_of(checked))


#: Within one unit, signals sorted by their largest |value| start a new panel where one is
#: more than this many times the one before it (so a thrust of 15 N does not flatten a
#: disturbance force of 0.1 N, nor a rotor speed near 600 rad/s a rate of a few rad/s).
PANEL_SPREAD = 30.0


def signal_panels(rec, units=None) -> dict:
    """The recorded signals grouped into panels by unit, as people read them.

    Every numeric column (``time`` aside) is converted by :func:`for_people` (angles to
    degrees), grouped by its shown unit, and each group split at every gap of more than
    :data:`PANEL_SPREAD` between the largest |values| of consecutive signals (signals that
    stay at 0 go with the smallest). Returns ``{panel label: {column: values}}`` in the
    order of first appearance; a panel's label is its unit in brackets (``[deg]``,
    ``[N.m]``; ``[no unit declared]`` for columns of unknown unit), numbered when a unit
    has several panels.
    """
    units = units or {}
    by_unit: dict[str, list] = {}
    for name in rec.dtype.names[1:]:
        if rec.dtype[name].kind not in "fiub":
            continue
        y, unit = for_people(np.asarray(rec[name], dtype=float), units.get(name, ""), name)
        finite = np.abs(y[np.isfinite(y)])
        scale = float(finite.max()) if finite.size else 0.0
        by_unit.setdefault(unit or "no unit declared", []).append((scale, name, y))
    panels: dict[str, dict] = {}
    for unit, items in by_unit.items():
        groups: list[list] = [[]]
        last = 0.0
        for scale, name, y in sorted(items, key=lambda it: it[0]):
            if last > 0.0 and scale > PANEL_SPREAD * last:
                groups.append([])
            groups[-1].append((name, y))
            last = scale
        order = {name: i for i, (_, name, _) in enumerate(items)}
        for i, group in enumerate(groups):
            label = f"[{unit}]" if len(groups) == 1 else f"[{unit}] ({i + 1}/{len(groups)})"
            panels[label] = {n: y for n, y in sorted(group, key=lambda g: order[g[0]])}
    return panels


def plot_signals(rec, path: Path, units=None, flown: str = "") -> bool:
    """Every numeric recorded signal, in panels by unit (:func:`signal_panels`), each axis
    labelled with its unit; False if there is none."""
    panels = signal_panels(rec, units)
    if not panels:
        return False
    t = np.asarray(rec["time"])
    plot_series(t, panels, path, "", _title("Recorded signals, by unit", flown))
    return True


def _title(what: str, flown: str) -> str:
    """A figure's title: what it shows, then what flew (on a line of its own)."""
    return f"{what}\n{flown}" if flown else what


def simulate_figures(rec, out: Path, roles=mt.DEFAULT_ROLES, groups=None, units=None,
                     flown: str = "") -> list[str]:
    """The figures of one run; returns the file names written.

    ``groups`` (from :func:`metrics_plan`) limits the quadrotor figures to what the
    record holds; None: decide from the record's columns. ``units`` (column -> unit) label
    the signals figure; ``flown`` (what flew) goes into every title.
    """
    t = np.asarray(rec["time"])
    files = []
    if plot_signals(rec, out / "signals.png", units, flown):
        files.append("signals.png")
    pl = roles.plant
    if _has(rec, f"{pl}.x", f"{pl}.y", f"{pl}.z"):
        plot_path(rec, out / "path3d.png", roles, flown)
        files.append("path3d.png")
    allowed = set(METRIC_GROUPS if groups is None else groups)
    if _POSITION in allowed and _has(rec, *METRIC_GROUPS[_POSITION][1](roles)):
        pe = mt.position_errors(rec, roles)
        plot_series(t, {f"e_{a}": {"": pe[a]} for a in mt.AXES}, out / "position_errors.png",
                    "[m]", _title("Position errors (Fig. 3)", flown))
        files.append("position_errors.png")
    attitude = list(METRIC_GROUPS)[1]
    if attitude in allowed and _has(rec, *METRIC_GROUPS[attitude][1](roles)):
        sp = mt.attitude_setpoints(rec, roles)
        plot_series(
            t,
            {a: {"set-point": np.degrees(sp[a]), "flown": np.degrees(rec[f"{pl}.{a}"])}
             for a in mt.ANGLES},
            out / "euler_angles.png", "[deg]",
            _title("Euler angles and set-points (Fig. 5)", flown))
        ae = mt.attitude_errors(rec, roles)
        plot_series(t, {f"e_{a}": {"": np.degrees(ae[a])} for a in mt.ANGLES},
                    out / "attitude_errors.png", "[deg]",
                    _title("Attitude errors (Fig. 6)", flown))
        files += ["euler_angles.png", "attitude_errors.png"]
    actuation = [f"{pl}.T_act", *(f"{pl}.M{a}_act" for a in mt.AXES),
                 *(f"{pl}.w{i}" for i in range(1, 5))]
    if _has(rec, *actuation):
        plot_series(
            t,
            {
                "thrust T [N]": {"applied": rec[f"{pl}.T_act"]},
                "torques M [N.m]": {f"M{a}": rec[f"{pl}.M{a}_act"] for a in mt.AXES},
                "rotor speeds w [rad/s]": {f"w{i}": rec[f"{pl}.w{i}"] for i in range(1, 5)},
            },
            out / "actuation.png", "",
            _title("Applied thrust, torques and rotor speeds", flown))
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


def _paper_row(rec, m: dict, info: dict, plan: MetricsPlan | None) -> tuple[str | None, str]:
    """The paper's row the report compares with, or None and why: the plan's, unless the
    record does not cover the paper's 0-100 s (a run stopped or failed early)."""
    if plan is None:
        return None, "the controllers that flew are not known here"
    if plan.paper_row is None:
        return None, plan.no_paper_row
    end = float(rec["time"][-1]) if len(rec) else 0.0
    if not math.isclose(end, PAPER_T_END, rel_tol=1e-9):
        return None, f"the record ends at t = {end:g} s, Table 2 is over 0-100 s"
    if info.get("failed") or info.get("interrupted"):
        return None, "the run did not complete"
    return plan.paper_row, ""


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
    row, why_not = _paper_row(rec, m, info, plan)
    if plan is not None:
        m["controllers"] = {c.role: c.as_json() for c in plan.controllers}
    m["paper_table2"] = ({"row": row, "title": PAPER_ROW_TITLES[row], **PAPER_TABLE2[row]}
                         if row else {"row": None, "why_not": why_not})
    m["units"] = {k: metric_unit(k) for k in sorted(m) if metric_unit(k)}
    m["units_note"] = ("metrics.json and result.csv hold SI units, angles in rad and "
                       "angular rates in rad/s; report.md and the figures show them in deg "
                       "and deg/s")
    write_json(m, out / "metrics.json")
    groups = plan.groups if plan is not None else None
    flown = plan.flown if plan is not None else ""
    units = plan.units if plan is not None else None
    files = simulate_figures(rec, out, roles, groups, units, flown) if len(rec) > 1 else []
    lines = [f"# quadfmu simulate: {Path(str(info.get('assembly', ''))).name}", ""]
    if plan is not None and plan.controllers:
        lines += ["| role | component | FMU | key | preset |", "|---|---|---|---|---|"]
        lines += [f"| {c.role} | {c.component} | {c.fmu} (`{c.file}`) | {c.key or '–'} | "
                  f"{c.preset or '–'} |" for c in plan.controllers] + [""]
    n_rows = info.get("n_rows_written", len(rec))
    lines += [f"Run of {float(rec['time'][-1]) if len(rec) else 0.0:g} s, {n_rows} rows, "
              f"{len(rec.dtype.names) - 1} recorded signals; wall time "
              f"{info.get('wall_time_s', 0):.1f} s.", ""]
    if info.get("fmus"):  # the files flown (docs/cosim.md, FMU look-up)
        lines += ["| component | FMU file flown |", "|---|---|"]
        lines += [f"| {c} | `{p}` |" for c, p in info["fmus"].items()] + [""]
    lines += _summary_lines(m, info, plan)
    if "rms_ex" in m:
        if row:
            p = PAPER_TABLE2[row]
            lines += [
                f"| RMS error | this run [m] | paper, {PAPER_ROW_TITLES[row]} (Table 2) [m] |",
                "|---|---|---|",
            ]
            for a in mt.AXES:
                lines.append(f"| e_{a} | {m[f'rms_e{a}']:.5f} | {p[f'rms_e{a}']:.5f} |")
            lines += ["", "Both over the paper's scenario, 0-100 s.", ""]
        else:
            lines += ["| RMS error | this run [m] |", "|---|---|"]
            lines += [f"| e_{a} | {m[f'rms_e{a}']:.5f} |" for a in mt.AXES]
            lines += ["", f"No row of the paper's Table 2 to compare with: {why_not}.", ""]
        extra = [k for k in sorted(m) if k.startswith(("max_abs_e", "mae_", "effort", "chatter",
                                                         "saturated"))]
        if extra:
            lines += [ANGLE_UNITS_NOTE, "", "| metric | value | unit |", "|---|---|---|"]
            for k in extra:
                value, unit = for_people(m[k], metric_unit(k))
                lines.append(f"| {k} | {value:.6g} | {unit} |")
            lines.append("")
    for f in files:
        lines += [f"![{f}]({f})", ""]
    atomic_write(out / "report.md", "\n".join(lines))
    return m
