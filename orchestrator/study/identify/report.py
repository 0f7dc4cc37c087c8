"""The outputs of Algorithm 1: ``identify.md``, the figure, the JSON files and the
MFISMC defaults file."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write, atomic_write_json
from orchestrator.study.identify.algorithm import IdentifyResult, fmt_diag
from orchestrator.study.identify.options import DEFAULTS_FILE, DEFAULTS_RELATIVE
from orchestrator.study.identify.regression import check_G, physics_check, stack_fg


def _row_text(row) -> str:
    return "[" + ", ".join(json.dumps(float(x)) for x in row) + "]"


def defaults_text(F1, G, source: str) -> str:
    """JSON text in the layout of ``mfismc_defaults.json`` (one matrix row per line)."""
    F1 = np.asarray(F1, dtype=float)
    G = np.asarray(G, dtype=float)
    if F1.shape != (3, 6) or G.shape != (3, 3):
        raise ValueError(f"F1 and G must be 3 x 6 and 3 x 3, got {F1.shape} and {G.shape}")
    if not (np.isfinite(F1).all() and np.isfinite(G).all()):
        raise ValueError("F1 and G must be finite")

    def mat(m):
        return "[\n" + ",\n".join(f"    {_row_text(r)}" for r in m) + "\n  ]"

    return (
        "{\n"
        f'  "F1": {mat(F1)},\n'
        f'  "G": {mat(G)},\n'
        f'  "source": {json.dumps(source, ensure_ascii=False)}\n'
        "}\n"
    )


def source_line(result: IdentifyResult, command: str) -> str:
    """The ``source`` string of identified.json / mfismc_defaults.json."""
    o = result.options
    last = result.final
    state = (f"converged after {result.n_iterations} iteration(s), relative change "
             f"{last.change:.3g} <= eps {o.eps:g}" if result.converged
             else f"NOT converged after {result.n_iterations} iteration(s) (last relative "
                  f"change {last.change if last.change is None else f'{last.change:.3g}'}, "
                  f"eps {o.eps:g})")
    return (f"identified by Algorithm 1 (`{command}`) on {result.started[:10]}: experiment 0 "
            f"flown by the attitude PID, then AttitudeMFISMC; T1 = {o.t1:g} s on "
            f"{Path(o.assembly).name}, noise {'on' if o.noise else 'off'}; {state}")


def update_defaults(F1, G, source: str, path: str | os.PathLike | None = None) -> Path:
    """Rewrite the shipped MFISMC defaults atomically (the only writer of that file).

    Parameters
    ----------
    F1, G : array_like
        3 x 6 and 3 x 3.
    source : str
        Provenance line.
    path : path, optional
        Default ``src/controller_fmu/data/mfismc_defaults.json``.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    check_G(G, 0)
    path = DEFAULTS_FILE if path is None else Path(path)
    atomic_write(path, defaults_text(F1, G, source))
    return path


def _shipped_defaults() -> dict | None:
    """The shipped F1, G (read after every flight: importing controller_fmu into this
    process would pin the FMUs to this copy of the package, docs/tools.md, Shared interpreter)."""
    try:
        from controller_fmu.laws.mfismc import load_defaults
    except ImportError:  # pragma: no cover - the project is installed editable
        return None
    return load_defaults()


def plot_iterations(result: IdentifyResult, path: Path) -> None:
    """Every element of F1 and G against the iteration (the paper's Fig. 4)."""
    from orchestrator.study.report import pyplot, save_figure

    plt = pyplot()

    its = [it.index for it in result.iterations]
    F1 = np.array([it.F1 for it in result.iterations])
    G = np.array([it.G for it in result.iterations])
    cmap = plt.get_cmap("tab20")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, arr, name, (nr, nc) in ((a1, F1, "F1", (3, 6)), (a2, G, "G", (3, 3))):
        for i in range(nr):
            for j in range(nc):
                ax.plot(its, arr[:, i, j], marker="o", ms=3, lw=1,
                        color=cmap((i * nc + j) % 20),
                        ls="-" if i == j or (name == "F1" and j < 3) else "--",
                        label=f"{name}[{i + 1},{j + 1}]")
        ax.set_xlabel("iteration (0: PID experiment)")
        ax.set_title(f"elements of {name}")
        ax.set_xticks(its)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=3 if name == "F1" else 1, loc="upper right")
    a1.set_ylabel("F1 element [1/s², 1/s]")
    a2.set_ylabel("G element [1/(kg m²)]")
    fig.suptitle("Algorithm 1: identified F1 and G per iteration (cf. the paper's Fig. 4)")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def _matrix_md(m, fmt="{:.4f}") -> list[str]:
    m = np.asarray(m)
    lines = ["| " + " | ".join(f"col {j + 1}" for j in range(m.shape[1])) + " |",
             "|" + "---|" * m.shape[1]]
    lines += ["| " + " | ".join(fmt.format(x) for x in row) + " |" for row in m]
    return lines


def summary(result: IdentifyResult, defaults: dict | None = None) -> dict:
    """The figures of ``identify.md``: convergence, physics check, distance to defaults."""
    o = result.options
    out = {
        "converged": result.converged,
        "iterations": result.n_iterations,
        "experiments": len(result.iterations),
        "final_change": result.final.change,
        "eps": o.eps,
        "wall_time_s": result.wall_time_s,
        "physics": physics_check(result.G, o.inertia()),
        "J": list(o.inertia()),
    }
    if defaults is not None:
        FG = stack_fg((result.F1, result.G))
        D = stack_fg((defaults["F1"], defaults["G"]))
        Gd = np.asarray(defaults["G"], dtype=float)
        out["vs_defaults"] = {
            "rel_frobenius_FG": float(np.linalg.norm(FG - D) / np.linalg.norm(D)),
            "rel_frobenius_G": float(np.linalg.norm(result.G - Gd) / np.linalg.norm(Gd)),
            "max_abs_F1_diff": float(np.max(np.abs(result.F1 - np.asarray(defaults["F1"])))),
            "source": defaults.get("source", ""),
        }
    return out


def _header_md(result: IdentifyResult, command: str) -> list[str]:
    """Title, command, scenario and what each experiment flies."""
    o = result.options
    noise = (f"on (attitude std {o.noise_std:g} rad, rate std {o.noise_std_rate:g} rad/s)"
             if o.noise else "off")
    return [
        "# Algorithm 1: identification of the MFISMC's F1 and G",
        "",
        f"Command: `{command}` (started {result.started}, {result.wall_time_s:.1f} s wall).",
        f"Scenario: {Path(o.assembly).name}, T1 = {o.t1:g} s per experiment, noise {noise}, "
        f"ε = {o.eps:g}, at most {o.max_iter} iterations.",
        "",
        "Experiment 0 flies the attitude PID; iteration i flies the AttitudeMFISMC with the "
        "F1, G regressed from experiment i − 1. Each regression pairs row k's measured x_l "
        "and applied torque (`*_act`, held over [t_k, t_{k+1})) with the forward difference "
        "of the measured rates, saturated steps dropped (docs/experiments.md, Identification).",
        "",
    ]


def _convergence_md(result: IdentifyResult, s: dict) -> list[str]:
    """The verdict and one table row per experiment."""
    eps = result.options.eps
    lines = ["## Convergence", ""]
    if result.converged:
        lines.append(f"**Converged after {s['iterations']} iteration(s)** "
                     f"(relative change {s['final_change']:.3e} ≤ ε = {eps:g}).")
    else:
        ch = s["final_change"]
        lines.append(f"**Not converged** after {s['iterations']} iteration(s) (last relative "
                     f"change {'-' if ch is None else f'{ch:.3e}'} > ε = {eps:g}).")
    lines += [
        "",
        "| iteration | controller | relative change | samples | dropped (saturated) | "
        "G diag | cond G | wall [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for it in result.iterations:
        ch = "-" if it.change is None else f"{it.change:.3e}"
        lines.append(f"| {it.index} | {it.controller} | {ch} | {it.n_samples} | "
                     f"{it.n_saturated} | {fmt_diag(it.G)} | {it.cond_G:.3f} | "
                     f"{it.wall_time_s:.1f} |")
    return lines


def _estimate_md(result: IdentifyResult, s: dict) -> list[str]:
    """The final G and F1, and G against diag(1/J)."""
    ph = s["physics"]
    ref = ph["reference_diag"]
    lines = [
        "",
        "![F1 and G per iteration](iterations.png)",
        "",
        "## Final estimate",
        "",
        "G:",
        "",
        *_matrix_md(result.G),
        "",
        "F1 (columns φ θ ψ p q r):",
        "",
        *_matrix_md(result.F1),
        "",
        "## Physics check: G against diag(1/Jx, 1/Jy, 1/Jz)",
        "",
        f"J = {', '.join(f'{j:g}' for j in s['J'])} kg m²; "
        f"1/J = {', '.join(f'{x:.4f}' for x in ref)}.",
        "",
        "| axis | G_ii | 1/J_i | relative error |",
        "|---|---|---|---|",
    ]
    for a, g, r, e in zip("xyz", ph["diag"], ref, ph["diag_rel_error"], strict=True):
        lines.append(f"| {a} | {g:.4f} | {r:.4f} | {100 * e:+.3f} % |")
    return lines + [
        "",
        f"Largest relative diagonal error {100 * ph['max_abs_diag_rel_error']:.3f} %; "
        f"largest off-diagonal |G_ij| / |G_ii| {100 * ph['max_offdiag_rel']:.3f} %.",
        "The true F1 is near 0 (f2 is quadratic in the rates); the identified F1 is the "
        "least-squares linearisation of f2 and of what the regressors correlate with along "
        "this flight.",
    ]


def _vs_defaults_md(s: dict) -> list[str]:
    """The distance to the shipped defaults (when they could be read)."""
    if "vs_defaults" not in s:
        return []
    v = s["vs_defaults"]
    return [
        "",
        "## Against the shipped defaults",
        "",
        f"`{DEFAULTS_RELATIVE.as_posix()}` ({v['source']}):",
        f"relative Frobenius difference ‖[F1 G] − [F1 G]_shipped‖ / ‖[F1 G]_shipped‖ = "
        f"{v['rel_frobenius_FG']:.3e}; G alone {v['rel_frobenius_G']:.3e}; "
        f"largest |ΔF1| element {v['max_abs_F1_diff']:.4f}.",
    ]


def report_md(result: IdentifyResult, s: dict, command: str) -> str:
    """The text of ``identify.md`` (``s``: :func:`summary` of ``result``)."""
    lines = [*_header_md(result, command), *_convergence_md(result, s),
             *_estimate_md(result, s), *_vs_defaults_md(s), ""]
    return "\n".join(lines)


def write_outputs(result: IdentifyResult, out: str | os.PathLike, command: str) -> dict:
    """Write iterations.json, identified.json, iterations.png and identify.md under ``out``.

    Returns
    -------
    dict
        The summary figures (as in identify.md).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    o = result.options
    s = summary(result, _shipped_defaults())
    atomic_write_json(out / "iterations.json", {
        "command": command,
        "started": result.started,
        "options": {
            "t1": o.t1, "eps": o.eps, "max_iter": o.max_iter, "noise": o.noise,
            "noise_std": o.noise_std, "noise_std_rate": o.noise_std_rate, "seed": o.seed,
            "assembly": o.assembly, "params": [list(p) for p in o.params],
            "fmu_dir": o.fmu_dir,
        },
        "converged": result.converged,
        "wall_time_s": result.wall_time_s,
        "iterations": [it.to_json() for it in result.iterations],
    })
    atomic_write(out / "identified.json",
                  defaults_text(result.F1, result.G, source_line(result, command)))
    plot_iterations(result, out / "iterations.png")
    atomic_write(out / "identify.md", report_md(result, s, command))
    atomic_write_json(out / "summary.json", s)
    return s


def write_partial(iterations, out: str | os.PathLike, command: str, error: str) -> None:
    """iterations.json of a run that stopped early (with the error)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "iterations.json", {
        "command": command, "error": error, "converged": False,
        "iterations": [it.to_json() for it in iterations]})
