"""What ``quadfmu tune-baselines`` writes beside its JSON: tuning.md and convergence.png."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write


def write_report(out: Path, r: dict) -> None:
    """tuning.md: the flights, the procedure, the scores and the gains chosen."""
    o = r["options"]
    lines = [
        "# quadfmu tune-baselines",
        "",
        f"Tuning flight: upward spiral, {o['t_end']:g} s (re-flown for {2 * o['t_end']:g} s "
        "in stage 3), "
        "MFISMC attitude loop; overrides " + ", ".join(
            f"`{k}={v}`" for k, v in r["tuning_flight"].items()) + ".",
        "",
        "Metric J = sqrt(rms_ex² + rms_ey² + rms_ez²) [m]; every candidate must first pass "
        "the stability check (1 m hover step, 5 s: within 5 cm over the last second, no "
        "rotor saturated). Procedure: bandwidth grid "
        f"{o['grid']} (x–y × z), then Nelder–Mead on log-gains, {o['fev_per_knob']} "
        "flights per knob; placeholders kept unless beaten (raw score) on both horizons.",
        "",
        "| baseline | J placeholders | J tuned | J placeholders (2×) | J tuned (2×) "
        "| check step, placeholders | check step, tuned | flights | choice |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for law, s in r["summary"].items():
        lines.append(f"| {law} | {s['J_placeholder']:.6f} | {s['J_tuned']:.6f} | "
                     f"{s['J_placeholder_2x']:.6f} | {s['J_tuned_2x']:.6f} | "
                     f"{s['placeholder_check']} | {s['tuned_check']} | "
                     f"{s['evaluations']} | {s['choice']} |")
    for law, s in r["summary"].items():
        if s["choice"] != "tuned" and s["placeholder_check"] != "passed":
            lines += ["", f"**{law}**: the placeholders, kept by the never-detune rule, do "
                      f"not pass the stability check themselves ({s['placeholder_check']}); "
                      "the rule compares them on the tuning flight alone."]
    lines += ["", "Gains chosen:", ""]
    for law, g in r["gains"].items():
        lines.append(f"- **{law}**: " + ", ".join(f"{k} = {v:g}" for k, v in g.items()))
    lines += ["", "Against the committed file:", ""] + [f"- {d}" for d in r["diff"]]
    lines += ["", f"Wall time {r['wall_time_s']:.0f} s. "
              + ("The committed file was rewritten." if r["updated_defaults"] else
                 "The committed file was not changed (use `--update-defaults`)."), "",
              "![convergence](convergence.png)", ""]
    atomic_write(out / "tuning.md", "\n".join(lines))


def plot_convergence(out: Path, grid: dict, nm: dict) -> None:
    """convergence.png: the best J so far per baseline, grid then Nelder–Mead."""
    from orchestrator.study.report import pyplot, save_figure

    plt = pyplot()

    fig, ax = plt.subplots(figsize=(7, 4))
    for i, law in enumerate(grid):
        js = [r["J"] for r in grid[law]] + [r["J"] for r in nm.get(law, [])]
        best = np.minimum.accumulate(js)
        ax.semilogy(np.arange(1, len(js) + 1), best, f"C{i}", label=f"{law} (best so far)")
        ax.axvline(len(grid[law]) + 0.5, color=f"C{i}", ls=":", lw=0.8)
    ax.set_xlabel("flight (grid, then Nelder-Mead)")
    ax.set_ylabel("J [m]")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, out / "convergence.png", dpi=110)
