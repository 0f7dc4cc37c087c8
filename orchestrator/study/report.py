"""Figures (PNG) and Markdown reports beside the CSV data."""

from __future__ import annotations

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


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_json(obj, path: Path) -> None:
    """``obj`` as JSON (indent 2, sorted keys), atomically, with the project's encoder."""
    atomic_write_json(path, obj)


def _has(rec, *cols):
    return all(c in rec.dtype.names for c in cols)


def plot_path(rec, path: Path, roles=mt.DEFAULT_ROLES):
    plt = _plt()
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    tr, pl = roles.trajectory, roles.plant
    if _has(rec, f"{tr}.xd"):
        ax.plot(rec[f"{tr}.xd"], rec[f"{tr}.yd"], rec[f"{tr}.zd"], "k--", lw=1, label="reference")
    ax.plot(rec[f"{pl}.x"], rec[f"{pl}.y"], rec[f"{pl}.z"], "C0", lw=1.2, label="flown")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend()
    fig.tight_layout()
    atomic_save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_series(t, series: dict, path: Path, ylabel: str, title: str, sharex=True):
    """One panel per key of ``series``; each value is {label: array}."""
    plt = _plt()
    n = len(series)
    fig, axes = plt.subplots(n, 1, figsize=(8, 1.9 * n + 0.6), sharex=sharex, squeeze=False)
    for ax, (name, curves) in zip(axes[:, 0], series.items(), strict=True):
        for label, y in curves.items():
            style = "k--" if "reference" in label or "set-point" in label else "-"
            ax.plot(t, y, style, lw=1, label=label)
        ax.set_ylabel(f"{name} {ylabel}".strip())
        ax.grid(alpha=0.3)
        if len(curves) > 1:
            ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].set_title(title)
    fig.tight_layout()
    atomic_save_figure(fig, path, dpi=110)
    plt.close(fig)


def simulate_figures(rec, out: Path, roles=mt.DEFAULT_ROLES) -> list[str]:
    """The figures of one run; returns the file names written."""
    t = np.asarray(rec["time"])
    files = []
    pl = roles.plant
    plot_path(rec, out / "path3d.png", roles)
    files.append("path3d.png")
    if _has(rec, f"{roles.trajectory}.xd"):
        pe = mt.position_errors(rec, roles)
        plot_series(t, {f"e_{a}": {"": pe[a]} for a in mt.AXES}, out / "position_errors.png",
                    "[m]", "Position errors (Fig. 3)")
        files.append("position_errors.png")
    if _has(rec, f"{roles.position}.phid", f"{roles.trajectory}.psid"):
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
    if _has(rec, f"{pl}.T_act"):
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


def simulate_report(rec, out: Path, info: dict, roles=mt.DEFAULT_ROLES) -> dict:
    """metrics.json, figures and report.md for one simulate run."""
    out = Path(out)
    m = mt.compute(rec, roles) if _has(rec, f"{roles.plant}.x") and len(rec) > 1 else {}
    m.update({k: v for k, v in info.items() if v is not None})
    write_json(m, out / "metrics.json")
    files = simulate_figures(rec, out, roles) if len(rec) > 1 else []
    lines = [f"# quadfmu simulate: {Path(str(info.get('assembly', ''))).name}", ""]
    if info.get("failed"):
        lines += [f"**The run failed:** {info['failed']}", ""]
    if "rms_ex" in m:
        p = PAPER_TABLE2["proposed"]
        lines += [
            f"Run of {m['t_end']:g} s, {m['n_rows']} rows; "
            f"wall time {info.get('wall_time_s', 0):.1f} s.",
            "",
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
