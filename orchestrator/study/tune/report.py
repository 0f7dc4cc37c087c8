"""``tune.md`` and the figures of a tuning run (learning curves, the paper's Fig. 8)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write
from orchestrator.study.tune.options import CHANNELS, ERRORS, PAPER_REDUCTION, RATE_OF
from orchestrator.study.tune.state import Baseline


def plot_learning(logs: Sequence[Sequence[Mapping]], baseline: Baseline, path: Path) -> None:
    """Reward and S̄ per channel vs episode, one line per agent."""
    from orchestrator.study.report import pyplot, save_figure

    plt = pyplot()

    fig, axs = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for i, c in enumerate(CHANNELS):
        for lg in logs:
            if not lg:
                continue
            ag = lg[0]["agent"]
            ep = np.array([e["episode"] for e in lg])
            r = np.array([e["reward"][c] for e in lg], dtype=float)
            s = np.array([e["S"][c] if e["S"] else np.nan for e in lg])
            k = min(10, len(r))
            ma = np.convolve(r, np.ones(k) / k, mode="valid")
            (line,) = axs[0, i].plot(ep, r, ".", ms=3, alpha=0.4)
            axs[0, i].plot(ep[k - 1:], ma, color=line.get_color(), label=f"agent {ag}")
            axs[1, i].plot(ep, s, color=line.get_color(), lw=0.9, label=f"agent {ag}")
        axs[1, i].axhline(baseline.S[c], color="k", ls="--", lw=1, label="original S")
        axs[0, i].set_title(f"channel {c}/{RATE_OF[c]}")
        axs[0, i].set_ylabel("reward (dots; line: mean of 10)")
        axs[1, i].set_ylabel(f"S̄ = Ē_{c} + Ē_{RATE_OF[c]} (deg, deg/s)")
        axs[1, i].set_xlabel("episode")
        axs[0, i].set_ylim(-2.3, 2.3)
        axs[1, i].legend(fontsize=7)
    axs[0, 0].legend(fontsize=7)
    fig.suptitle("SARSA tuning of the MFISMC (k1, τ): learning curves")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)


def plot_fig8(before: Mapping, after: Mapping, noise_before: Mapping, noise_after: Mapping,
              path: Path) -> None:
    """The paper's Fig. 8: MAE per angle and rate, original vs tuned (noise off and on)."""
    from orchestrator.study.report import pyplot, save_figure

    plt = pyplot()

    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2))
    groups = (("Euler angles", ("phi", "theta", "psi"), "MAE (deg)"),
              ("body rates", ("p", "q", "r"), "MAE (deg/s)"))
    w = 0.2
    for ax, (title, names, unit) in zip(axs, groups, strict=True):
        x = np.arange(len(names))
        ax.bar(x - 1.5 * w, [before[n] for n in names], w, label="original, noise off",
               color="tab:gray")
        ax.bar(x - 0.5 * w, [after[n] for n in names], w, label="SARSA-tuned, noise off",
               color="tab:blue")
        for off, sp, col, lab in ((0.5, noise_before, "tab:gray", "original, noise on"),
                                  (1.5, noise_after, "tab:blue", "SARSA-tuned, noise on")):
            if names[0] in sp:
                ax.bar(x + off * w, [sp[n]["mean"] for n in names], w,
                       yerr=[sp[n]["sd"] for n in names], color=col, alpha=0.45,
                       hatch="//", label=lab, capsize=3)
        ax.set_xticks(x, names)
        ax.set_ylabel(unit)
        ax.set_title(title)
        ax.legend(fontsize=7)
    fig.suptitle("MAE of the attitude errors before and after SARSA (cf. the paper's Fig. 8)")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)


def _fmt_spread(sp: Mapping, k: str) -> str:
    if k not in sp:
        return "n/a"
    d = sp[k]
    return f"{d['mean']:.4f} ± {d['sd']:.4f} [{d['min']:.4f}, {d['max']:.4f}]"


def _settings_md(summary: Mapping) -> list[str]:
    """The title, the run's settings, and where the chosen set came from."""
    o = summary["options"]
    return [
        "# SARSA tuning of the attitude MFISMC (k1, τ)", "",
        f"Assembly `{summary['assembly']}`, episode length T1 = {summary['t1']:g} s, "
        f"learning with noise {'on' if summary['learn_noise'] else 'off'}; "
        f"{o['agents']} agents × {summary['episodes']} episodes "
        f"({summary['flights']} learning flights with the original, "
        f"{summary['failed_flights']} failed), seed {o['seed']}, "
        f"α = {o['alpha']}, γ = {o['gamma']}, ε = {o['epsilon']} × {o['epsilon_decay']}"
        f"/episode down to {o['epsilon_min']}, floors k1 ≥ {o['k1_floor']}, "
        f"τ ≥ {o['tau_floor']}.", "",
        f"Chosen: {summary['chosen_from']}.", "",
    ]


def _gains_md(summary: Mapping) -> list[str]:
    """Gains and noise-off MAEs, original against tuned, beside the paper's change."""
    b, t = summary["original"], summary["tuned"]
    lines = ["## Gains", "",
             "| channel | k1 original | k1 tuned | τ original | τ tuned |",
             "|---|---|---|---|---|"]
    for c in CHANNELS:
        lines.append(f"| {c} | {b['gains'][f'k1_{c}']:g} | {t['gains'][f'k1_{c}']:g} | "
                     f"{b['gains'][f'tau_{c}']:g} | {t['gains'][f'tau_{c}']:g} |")
    lines += [
        "", "## MAE against the raw set-points, noise off (deg, deg/s)", "",
        "| channel | E_l before | E_l after | E_j before | E_j after | S before | S after "
        "| change of S | paper |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in CHANNELS:
        j = RATE_OF[c]
        lines.append(
            f"| {c}/{j} | {b['mae'][c]:.4f} | {t['mae'][c]:.4f} | {b['mae'][j]:.4f} | "
            f"{t['mae'][j]:.4f} | {b['S'][c]:.4f} | {t['S'][c]:.4f} | "
            f"{summary['reduction'][c]:+.2f} % | {PAPER_REDUCTION[c]:+.2f} % |")
    return lines


def _noise_md(summary: Mapping) -> list[str]:
    """The noise-on re-flights: spread per error and the paired change of S."""
    noise = summary["noise"]
    nb, na = noise["original"], noise["tuned"]
    lines = [
        "", f"## Noise on: {nb['n']} re-flights each, plant noise_std = "
        f"{noise['noise_std']:g} rad, noise_std_rate = "
        f"{noise['noise_std_rate']:g} rad/s, fresh seeds "
        f"{noise['seeds']}", "",
        "mean ± sd [min, max] (deg, deg/s)", "",
        "| quantity | original | tuned |", "|---|---|---|",
    ]
    for k in (*ERRORS, *(f"S_{c}" for c in CHANNELS)):
        lines.append(f"| {k} | {_fmt_spread(nb, k)} | {_fmt_spread(na, k)} |")
    pr = noise.get("paired_change", {})
    if pr:
        lines += ["", "Paired change of S (same seed, tuned vs original), mean ± sd: " + ", ".join(
            f"{c} {pr[c]['mean']:+.2f} ± {pr[c]['sd']:.2f} %" for c in CHANNELS) + "."]
    return lines


def _notes_md(summary: Mapping) -> list[str]:
    """What limits the tuning: the rate errors' floor, and the noise-on verdict."""
    b = summary["original"]
    share = {c: b["mae"][RATE_OF[c]] / b["S"][c] if b["S"][c] else float("nan")
             for c in CHANNELS}
    lines = ["", "## Notes", "", "- Share of the rate error E_j in the original S: " + ", ".join(
        f"{c} {100 * share[c]:.0f} %" for c in CHANNELS) + ". The errors are taken against "
        "the raw set-points (docs/experiments.md, Attitude errors): φ̇d and θ̇d are central "
        "differences of the commanded φd, θd, whose step-to-step jumps no attitude gain can "
        "follow, so E_p and E_q have a floor that k1 and τ barely move."]
    pr = summary["noise"].get("paired_change", {})
    if pr:
        worse = [c for c in CHANNELS if pr[c]["mean"] > 0]
        if worse:
            lines.append("- With noise on, the tuned set is WORSE than the original in "
                         + ", ".join(worse) + " (paired change above): the set was chosen "
                         "noise-free; k1·tanh(k2·s2) passes the angle noise (τ·e3 in s2) to "
                         "the torques, the more so the larger k1 and τ, and the channels are "
                         "coupled through the position loop.")
        else:
            lines.append("- With noise on, the tuned set is no worse than the original in "
                         "any channel (paired change above).")
    return lines


def _files_md(out: Path, summary: Mapping) -> list[str]:
    """The figures, the files of the run, the wall time."""
    lines = [
        "", "## Figures", "",
        *((["Reward and S̄ per channel vs episode (one line per agent):", "",
            "![learning curve](learning_curve.png)", ""])
          if (out / "learning_curve.png").exists() else []),
        "MAEs before/after per channel (the paper's Fig. 8):", "",
        "![Fig. 8](fig8_mae.png)", "",
        "## Files", "",
        "- `tuned.json`: the chosen k1, τ (AttitudeMFISMC parameter names).",
        "- `summary.json`: every figure of this page; `original.json`: the baseline flight.",
        "- `agents/agent-NN.json`: Q-tables, generator states, episode log (written after "
        "every episode); `agents/agent-NN-best.json`: the agent's best qualifying set.",
        "",
        f"Wall time: {summary['wall_time_s']:.0f} s for this invocation"
        + (" (resumed)" if summary.get("resumed") else "") + ".",
    ]
    if summary.get("updated_defaults"):
        lines += ["", f"Written to `{summary['updated_defaults']}`: the copy "
                  "`quadfmu reproduce` re-flies."]
    return lines


def write_report(out: Path, summary: Mapping) -> None:
    """``tune.md``: settings, gains, MAEs, reductions beside the paper, noise-on spread."""
    out = Path(out)
    lines = [*_settings_md(summary), *_gains_md(summary), *_noise_md(summary),
             *_notes_md(summary), *_files_md(out, summary)]
    atomic_write(out / "tune.md", "\n".join(lines) + "\n")
