"""The figures of ``quadfmu compare``: Fig. 3 (position errors), Figs. 5–6 (attitude,
MFISMC against the attitude PID) and, with ``--noise``, Fig. 7; saved atomically."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from orchestrator.study.compare.options import ANGLES, AXES, CONTROLLERS, CompareOptions
from orchestrator.study.report import save_figure

LABELS = {"mfismc": "MFISMC", "pid": "PID"}
#: the right-hand column of the attitude figures shows the first ZOOM seconds
ZOOM = 5.0


def _pyplot():
    from orchestrator.study.report import pyplot

    return pyplot()


def _save(plt, fig, out: Path, name: str, files: list) -> None:
    fig.tight_layout()
    save_figure(fig, out / name, dpi=110)
    files.append(name)


def plot(results: Sequence[Mapping], out: Path, options: CompareOptions) -> list[str]:
    """Every figure of a comparison into ``out``; returns the file names written."""
    plt = _pyplot()
    files: list[str] = []
    curves = [r for r in results if r["group"] == "table" and r["seed"] == 0 and "series" in r]
    if curves:
        _save(plt, _fig3(plt, curves, options), out, "fig3_position_errors.png", files)
    for group in ("attitude", "noise"):
        pair = attitude_pair(results, group)
        if not pair:
            continue
        if group == "attitude":
            _save(plt, _fig5(plt, pair), out, "fig5_attitude.png", files)
        name = "fig6_attitude_errors.png" if group == "attitude" else \
            "fig7_noise_attitude_errors.png"
        _save(plt, _fig_errors(plt, pair, group, options), out, name, files)
    return files


def attitude_pair(results: Sequence[Mapping], group: str) -> dict:
    """``{attitude controller: series}`` of a group's flights (``attitude``: the MFISMC
    curve is the table's ASMC ``paper`` flight of seed 0)."""
    pair = {}
    for att in ("mfismc", "pid"):
        r = next((r for r in results if r["group"] == group and r["attitude"] == att
                  and "series" in r), None)
        if r is None and group == "attitude" and att == "mfismc":
            r = next((r for r in results if r["group"] == "table" and r["seed"] == 0
                      and r["key"] == "asmc-paper" and "series" in r), None)
        if r is not None:
            pair[att] = r["series"]
    return pair


def _fig3(plt, curves: Sequence[Mapping], options: CompareOptions):
    fig, axes = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    for i, r in enumerate(curves):
        s = r["series"]
        for ax, a in zip(axes, AXES, strict=True):
            ax.plot(s["t"], s[f"e_{a}"], f"C{i}", lw=0.9, label=CONTROLLERS[r["key"]][0])
    for ax, a in zip(axes, AXES, strict=True):
        ax.set_ylabel(f"e_{a} [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3)
    axes[0].set_title(f"Position errors (Fig. 3), {options.scenario}, MFISMC attitude loop")
    axes[-1].set_xlabel("t [s]")
    return fig


def _fig5(plt, pair: Mapping):
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), squeeze=False)
    for i, (att, s) in enumerate(pair.items()):
        for j, a in enumerate(ANGLES):
            for col in (0, 1):
                ax = axes[j, col]
                sel = slice(None) if col == 0 else s["t"] <= ZOOM
                ax.plot(s["t"][sel], np.degrees(s[a][sel]), f"C{i}", lw=0.9,
                        label=f"{LABELS[att]}")
                ax.plot(s["t"][sel], np.degrees(s[f"{a}_sp"][sel]), f"C{i}", ls="--",
                        lw=0.7, alpha=0.8, label=f"set-point ({LABELS[att]} run)")
    for j, a in enumerate(ANGLES):
        axes[j, 0].set_ylabel(f"{a} [°]")
        for col in (0, 1):
            axes[j, col].grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    axes[0, 0].set_title("Euler angles and raw set-points (Fig. 5)")
    _zoom_titles(axes)
    return fig


def _fig_errors(plt, pair: Mapping, group: str, options: CompareOptions):
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), squeeze=False)
    for i, (att, s) in enumerate(pair.items()):
        for j, a in enumerate(ANGLES):
            for col in (0, 1):
                sel = slice(None) if col == 0 else s["t"] <= ZOOM
                axes[j, col].plot(s["t"][sel], np.degrees(s[f"e_{a}"][sel]), f"C{i}",
                                  lw=0.8, label=LABELS[att])
    for j, a in enumerate(ANGLES):
        axes[j, 0].set_ylabel(f"e_{a} [°]")
        for col in (0, 1):
            axes[j, col].grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    title = ("Attitude errors (Fig. 6)" if group == "attitude" else
             f"Attitude errors with noise std {options.noise_std:g} rad (Fig. 7)")
    axes[0, 0].set_title(title)
    _zoom_titles(axes)
    return fig


def _zoom_titles(axes) -> None:
    axes[0, 1].set_title(f"first {ZOOM:g} s")
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
