"""``quadfmu reproduce``: the paper's whole study into one report.

Builds the FMUs under ``--out``, then runs, each as its own ``quadfmu`` command
in a subprocess (one co-simulation host per step, FMUs loaded from the fresh
build): the paper's scenario, Algorithm 1's identification, the Table 2
comparison (nominal, measurement noise, 20 % mass under-estimate) and the SARSA
result. By default it re-flies the committed identified and tuned parameters and
shows how a fresh identification compares; ``--full`` re-learns everything
(baseline tuning and SARSA too). It writes only under ``--out``: tracked files
never change.

Reduced runs (for a quick end-to-end check; the figures then are not the README's):
``--t-end S`` sets the flight length of every step (``simulate --t-end``, ``identify
--t1``, ``compare --t-end``, ``tune --t1`` and, with ``--full``, ``tune-baselines
--t-end``), ``--seeds N`` the RBF seeds per ASMC preset of both comparisons, and
``--refly N`` the noise-on re-flights of ``tune``. The report's command line names them.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from orchestrator.study.common import REPO, log


@dataclass(frozen=True)
class Step:
    """One sub-command of the study."""

    name: str
    title: str
    argv: tuple
    report: str  # the Markdown file the step writes in its folder


def steps(out: Path, full: bool, seeds: int, t_end: float | None = None,
          refly: int | None = None) -> list[Step]:
    """The sub-commands of the study, in order (the build excepted).

    ``t_end`` (None: each verb's default) is passed as every step's flight length;
    ``refly`` (None: tune's default) as tune's number of noise-on re-flights.
    """
    fmus = str(out / "fmus")
    common = ("--fmu-dir", fmus)

    def length(flag: str) -> tuple:
        return () if t_end is None else (flag, f"{t_end:g}")

    refly_arg = () if refly is None else ("--refly", str(refly))
    s = [
        Step("paper", "The paper's scenario (Fig. 2 assembly, 100 s circle)",
             ("simulate", *length("--t-end"), *common), "report.md"),
        Step("identify", "Algorithm 1: identification of F1 and G (Fig. 4)",
             ("identify", *length("--t1"), *common), "identify.md"),
    ]
    if full:
        s.append(Step("tune-baselines", "Tuning of the position baselines (spiral flight)",
                      ("tune-baselines", *length("--t-end"), *common), "tuning.md"))
    s += [
        Step("compare", "Table 2, Figs. 3, 5, 6 (nominal) and Fig. 7 (measurement noise, "
             "variance 2.5e-5 rad²): all controllers",
             ("compare", "--noise", "--seeds", str(seeds), *length("--t-end"), *common),
             "report.md"),
        Step("compare-mass20", "Mass under-estimate: every controller believes m = 1.2 kg",
             ("compare", "--scenario", "mass-20", "--seeds", str(seeds), *length("--t-end"),
              *common), "report.md"),
    ]
    if full:
        s.append(Step("tune", "SARSA tuning of the MFISMC gains (Fig. 8)",
                      ("tune", *length("--t1"), *refly_arg, *common), "tune.md"))
    else:
        s.append(Step("tune", "SARSA: the committed tuned gains re-flown (Fig. 8)",
                      ("tune", "--refly-only", *length("--t1"), *refly_arg, *common),
                      "tune.md"))
    return s


def _run(argv, cwd: Path, log_path: Path) -> tuple[int, float]:
    t = time.perf_counter()
    with open(log_path, "w") as fh:
        proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", *argv], cwd=cwd,
                              stdout=fh, stderr=subprocess.STDOUT, text=True)
    return proc.returncode, time.perf_counter() - t


def _demote_headings(text: str) -> str:
    return "\n".join("##" + line if line.startswith("#") else line for line in text.splitlines())


def _relink(text: str, folder: str) -> str:
    """Point a sub-report's relative image links into its folder."""
    import re

    return re.sub(r"\]\((?!https?:|/)([^)]+)\)", lambda m: f"]({folder}/{m.group(1)})", text)


def command_line(out: Path, full: bool = False, seeds: int = 3, t_end: float | None = None,
                 refly: int | None = None) -> str:
    """The ``quadfmu reproduce`` command of these options (for the report)."""
    parts = ["quadfmu reproduce", f"--out {out}"]
    if full:
        parts.append("--full")
    if seeds != 3:
        parts.append(f"--seeds {seeds}")
    if t_end is not None:
        parts.append(f"--t-end {t_end:g}")
    if refly is not None:
        parts.append(f"--refly {refly}")
    return " ".join(parts)


def _reduced_note(seeds: int, t_end: float | None, refly: int | None) -> list[str]:
    """The report's warning that a reduced run's figures are not the README's."""
    if seeds == 3 and t_end is None and refly is None:
        return []
    what = [f"flights of {t_end:g} s" if t_end is not None else "each verb's flight length",
            f"{seeds} RBF seed(s) per ASMC preset"]
    if refly is not None:
        what.append(f"{refly} noise-on re-flight(s) in tune")
    return [f"**Reduced run** ({', '.join(what)}): its figures are not the README's.", ""]


def reproduce(out: Path, full: bool = False, seeds: int = 3, t_end: float | None = None,
              refly: int | None = None) -> int:
    """Run the study into ``out``; returns the number of failed steps.

    ``t_end`` and ``refly`` reduce the run (see :func:`steps`); None keeps each verb's
    default, the study the README describes.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    log(f"reproduce: building the FMUs into {out / 'fmus'}")
    code, wall = _run(("build", "--out", str(out / "fmus")), REPO, out / "build.log")
    if code:
        log(f"reproduce: build failed, see {out / 'build.log'}")
        return 1
    done = [("build", "Build of the FMUs", code, wall, None)]
    for st in steps(out, full, seeds, t_end=t_end, refly=refly):
        folder = out / st.name
        log(f"reproduce: {st.name}: quadfmu {' '.join(st.argv)}")
        code, wall = _run((*st.argv, "--out", str(folder)), REPO, out / f"{st.name}.log")
        status = "ok" if code == 0 else f"FAILED (exit {code}, see {st.name}.log)"
        log(f"reproduce: {st.name}: {status}, {wall:.0f} s")
        done.append((st.name, st.title, code, wall, folder / st.report))
    total = time.perf_counter() - t_all
    lines = [
        "# quadfmu: reproduction of An, Zhou & Wang (2024)",
        "",
        f"Command: `{command_line(out, full, seeds, t_end, refly)}`; "
        f"total wall time {total / 60:.1f} min.",
        "",
        *_reduced_note(seeds, t_end, refly),
        "By default the committed identified F1, G and tuned gains are re-flown and a "
        "fresh identification is shown beside them; `--full` re-learns everything.",
        "",
        "| step | status | wall [s] |",
        "|---|---|---|",
    ]
    lines += [f"| {name} | {'ok' if c == 0 else 'FAILED'} | {w:.0f} |"
              for name, _, c, w, _ in done]
    lines.append("")
    for name, title, _, _, report in done[1:]:
        lines += [f"## {title}", ""]
        if report is not None and report.exists():
            lines += [_relink(_demote_headings(report.read_text()), name), ""]
        else:
            lines += [f"(no report: the step failed, see `{name}.log`)", ""]
    (out / "report.md").write_text("\n".join(lines))
    summary = {n: {"exit": c, "wall_s": w} for n, _, c, w, _ in done}
    summary["total_wall_s"] = total
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    failed = sum(1 for _, _, c, _, _ in done if c)
    log(f"reproduce: wrote {out / 'report.md'} ({total / 60:.1f} min, {failed} failed)")
    return failed


def _cmd(args) -> int:
    from orchestrator.study.verbs import new_out_dir, usage_error

    if args.t_end is not None and not args.t_end > 0:
        return usage_error(f"--t-end {args.t_end:g}: must be > 0 s")
    if args.seeds < 1 or (args.refly is not None and args.refly < 1):
        return usage_error("--seeds and --refly must be >= 1")
    out = Path(args.out) if args.out else new_out_dir(REPO / "results", "reproduce")
    failed = reproduce(out, full=args.full, seeds=args.seeds, t_end=args.t_end,
                       refly=args.refly)
    return 1 if failed else 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help="the whole study (build, scenario, identification, Table 2, noise, mass, SARSA) "
             "into one report.md",
    )
    p.add_argument("--out", default=None, help="output folder (default: new folder in results/)")
    p.add_argument("--full", action="store_true",
                   help="re-learn everything (baseline tuning, SARSA) instead of re-flying")
    p.add_argument("--seeds", type=int, default=3,
                   help="RBF seeds per ASMC preset in both comparisons (default 3)")
    p.add_argument("--t-end", type=float, default=None, metavar="S",
                   help="reduced run: every step's flight length, s (simulate --t-end, "
                        "identify --t1, compare --t-end, tune --t1, with --full also "
                        "tune-baselines --t-end; default: each verb's own, the README's study)")
    p.add_argument("--refly", type=int, default=None, metavar="N",
                   help="reduced run: tune's noise-on re-flights of each gain set "
                        "(default: tune's, 5)")
    p.set_defaults(func=_cmd)
