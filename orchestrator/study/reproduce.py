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
``--refly N`` the noise-on re-flights of ``tune``, ``--study-runs N`` the draws of the
robustness study (``quadfmu sweep studies/robust_table2.toml --runs N``). The report's
command line names them.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import dataclass, fields
from pathlib import Path

from orchestrator import resources
from orchestrator.cosim import master
from orchestrator.cosim.files import atomic_write, open_replacing
from orchestrator.study.common import log
from orchestrator.study.verbs import CHILDREN, add_options, option, options_from_args

#: the robustness study whose reduced version the main job runs (docs/sweep.md)
STUDY = resources.data_dir("studies") / "robust_table2.toml"
#: where the steps run: the checkout's top (``python -m orchestrator.cli`` imports it from
#: there), or the current folder for an installed copy
STEP_CWD = resources.checkout() or Path.cwd()


@dataclass(frozen=True)
class ReproduceOptions:
    """The options of ``quadfmu reproduce``: the one source of their defaults and help.

    The defaults are the study the README describes; ``t_end``, ``seeds`` below 3,
    ``refly`` and ``study_runs`` below 10 reduce it for a quick end-to-end check.
    """

    out: str | None = option(None, help="output folder (default: new folder in results/)")
    full: bool = option(False, help="re-learn everything (baseline tuning, SARSA) instead of "
                                    "re-flying the committed results")
    seeds: int = option(3, help="RBF seeds per ASMC preset in both comparisons "
                                "(default {default})")
    t_end: float | None = option(None, type=float, metavar="S",
                                 help="reduced run: every step's flight length, s (simulate "
                                      "--t-end, identify --t1, compare --t-end, tune --t1, "
                                      "sweep --t-end, with --full also tune-baselines "
                                      "--t-end; default: each verb's own, the README's study)")
    refly: int | None = option(None, type=int, metavar="N",
                               help="reduced run: tune's noise-on re-flights of each gain set "
                                    "(default: tune's, 5)")
    study_runs: int = option(10, metavar="N",
                             help="draws of the robustness study (sweep --runs; default "
                                  "{default}; the full study is 200 draws)")

    def __post_init__(self):
        if self.t_end is not None and not self.t_end > 0:
            raise ValueError(f"--t-end {self.t_end:g}: must be > 0 s")
        for name in ("seeds", "refly", "study_runs"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"--{name.replace('_', '-')} {value}: must be >= 1")

    def reduced(self) -> dict:
        """The options that differ from the README's study (``out`` and ``full`` aside)."""
        base = ReproduceOptions()
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name not in ("out", "full") and getattr(self, f.name) != getattr(base,
                                                                                      f.name)}


@dataclass(frozen=True)
class Step:
    """One sub-command of the study."""

    name: str
    title: str
    argv: tuple
    report: str  # the Markdown file the step writes in its folder


def steps(out: Path, opts: ReproduceOptions = ReproduceOptions()) -> list[Step]:
    """The sub-commands of the study, in order (the build excepted).

    ``opts.t_end`` (None: each verb's default) is passed as every step's flight length,
    ``opts.refly`` (None: tune's default) as tune's number of noise-on re-flights.
    """
    fmus = str(out / "fmus")
    common = ("--fmu-dir", fmus)
    seeds = ("--seeds", str(opts.seeds))

    def length(flag: str) -> tuple:
        return () if opts.t_end is None else (flag, f"{opts.t_end:g}")

    refly_arg = () if opts.refly is None else ("--refly", str(opts.refly))
    s = [
        Step("paper", "The paper's scenario (Fig. 2 assembly, 100 s circle)",
             ("simulate", *length("--t-end"), *common), "report.md"),
        Step("identify", "Algorithm 1: identification of F1 and G (Fig. 4)",
             ("identify", *length("--t1"), *common), "identify.md"),
    ]
    if opts.full:
        s.append(Step("tune-baselines", "Tuning of the position baselines (spiral flight)",
                      ("tune-baselines", *length("--t-end"), *common), "tuning.md"))
    s += [
        Step("compare", "Table 2, Figs. 3, 5, 6 (nominal) and Fig. 7 (measurement noise, "
             "variance 2.5e-5 rad²): all controllers",
             ("compare", "--noise", *seeds, *length("--t-end"), *common), "report.md"),
        Step("compare-mass20", "Mass under-estimate: every controller believes m = 1.2 kg",
             ("compare", "--scenario", "mass-20", *seeds, *length("--t-end"), *common),
             "report.md"),
    ]
    if opts.full:
        s.append(Step("tune", "SARSA tuning of the MFISMC gains (Fig. 8)",
                      ("tune", *length("--t1"), *refly_arg, *common), "tune.md"))
    else:
        s.append(Step("tune", "SARSA: the committed tuned gains re-flown (Fig. 8)",
                      ("tune", "--refly-only", *length("--t1"), *refly_arg, *common),
                      "tune.md"))
    s.append(Step("sweep", f"Robustness: Table 2 over {opts.study_runs} draws of an uncertain "
                  "plant (reduced robust Table 2)",
                  ("sweep", str(STUDY), "--runs", str(opts.study_runs), *length("--t-end"),
                   *common), "report.md"))
    return s


def _run(argv, cwd: Path, log_path: Path) -> tuple[int, float]:
    """Run one step in a subprocess; returns (exit status, wall time).

    The step runs in its own session, so a Ctrl-C at the terminal reaches this process
    only; an interruption (``master.Interrupted``) is passed on to the step as the same
    signal, once, and the step is waited for, so that it stops as its verb does (keeping
    what it keeps, removing its extracted FMUs); then the interruption goes on up.
    """
    t = time.perf_counter()
    with open_replacing(log_path) as fh:  # a link there is replaced, not followed
        proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *argv], cwd=cwd,
                                stdout=fh, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
        CHILDREN.add(proc)  # a second signal reaches it too (verbs.pass_on)
        try:
            proc.wait()
        except master.Interrupted as e:
            proc.send_signal(e.signal)
            proc.wait()
            raise
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        finally:
            CHILDREN.discard(proc)
    return proc.returncode, time.perf_counter() - t


def _demote_headings(text: str) -> str:
    return "\n".join("##" + line if line.startswith("#") else line for line in text.splitlines())


def _relink(text: str, folder: str) -> str:
    """Point a sub-report's relative image links into its folder."""
    import re

    return re.sub(r"\]\((?!https?:|/)([^)]+)\)", lambda m: f"]({folder}/{m.group(1)})", text)


def command_line(opts: ReproduceOptions) -> str:
    """The ``quadfmu reproduce`` command of these options (for the report)."""
    parts = ["quadfmu reproduce", f"--out {opts.out}"]
    if opts.full:
        parts.append("--full")
    for name, value in opts.reduced().items():
        shown = f"{value:g}" if isinstance(value, float) else str(value)
        parts.append(f"--{name.replace('_', '-')} {shown}")
    return " ".join(parts)


def _reduced_note(opts: ReproduceOptions) -> list[str]:
    """The report's warning that a reduced run's figures are not the README's."""
    if not opts.reduced():
        return []
    what = [f"flights of {opts.t_end:g} s" if opts.t_end is not None
            else "each verb's flight length",
            f"{opts.seeds} RBF seed(s) per ASMC preset",
            f"{opts.study_runs} draw(s) of the robustness study"]
    if opts.refly is not None:
        what.append(f"{opts.refly} noise-on re-flight(s) in tune")
    return [f"**Reduced run** ({', '.join(what)}): its figures are not the README's.", ""]


def reproduce(opts: ReproduceOptions) -> int:
    """Run the study into ``opts.out``; returns the number of failed steps."""
    out = Path(opts.out).resolve()  # the steps run in another folder (:data:`STEP_CWD`)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    log(f"reproduce: building the FMUs into {out / 'fmus'}")
    code, wall = _run(("build", "--out", str(out / "fmus")), STEP_CWD, out / "build.log")
    if code:
        log(f"reproduce: build failed, see {out / 'build.log'}")
        return 1
    done = [("build", "Build of the FMUs", code, wall, None)]
    for st in steps(out, opts):
        folder = out / st.name
        log(f"reproduce: {st.name}: quadfmu {' '.join(st.argv)}")
        t_step = time.perf_counter()
        try:
            code, wall = _run((*st.argv, "--out", str(folder)), STEP_CWD, out / f"{st.name}.log")
        except master.Interrupted:  # the report says what was done, then the CLI exits
            done.append((st.name, st.title, "interrupted", time.perf_counter() - t_step,
                         folder / st.report))
            _write_report(out, opts, done, time.perf_counter() - t_all)
            log(f"reproduce: interrupted during {st.name}; {out / 'report.md'} holds the "
                "steps done")
            raise
        status = "ok" if code == 0 else f"FAILED (exit {code}, see {st.name}.log)"
        log(f"reproduce: {st.name}: {status}, {wall:.0f} s")
        done.append((st.name, st.title, code, wall, folder / st.report))
    total = time.perf_counter() - t_all
    _write_report(out, opts, done, total)
    failed = sum(1 for _, _, c, _, _ in done if c)
    log(f"reproduce: wrote {out / 'report.md'} ({total / 60:.1f} min, {failed} failed)")
    return failed


def _status(code) -> str:
    return "ok" if code == 0 else "interrupted" if code == "interrupted" else "FAILED"


def _write_report(out: Path, opts: ReproduceOptions, done: list, total: float) -> None:
    lines = [
        "# quadfmu: reproduction of An, Zhou & Wang (2024)",
        "",
        f"Command: `{command_line(opts)}`; total wall time {total / 60:.1f} min.",
        "",
        *_reduced_note(opts),
        "By default the committed identified F1, G and tuned gains are re-flown and a "
        "fresh identification is shown beside them; `--full` re-learns everything. The "
        f"robustness study runs {opts.study_runs} of its 200 draws "
        f"(`quadfmu sweep {STUDY.stem}` runs them all).",
        "",
        "| step | status | wall [s] |",
        "|---|---|---|",
    ]
    lines += [f"| {name} | {_status(c)} | {w:.0f} |" for name, _, c, w, _ in done]
    lines.append("")
    for name, title, c, _, report in done[1:]:
        lines += [f"## {title}", ""]
        if c == "interrupted":
            lines += [f"(interrupted: what the step kept is in `{name}/`, its log in "
                      f"`{name}.log`)", ""]
        elif report is not None and report.exists():
            lines += [_relink(_demote_headings(report.read_text()), name), ""]
        else:
            lines += [f"(no report: the step failed, see `{name}.log`)", ""]
    atomic_write(out / "report.md", "\n".join(lines))
    summary = {n: {"exit": c, "wall_s": w} for n, _, c, w, _ in done}
    summary["total_wall_s"] = total
    atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")


def cmd_reproduce(args, stop=None) -> int:
    """Run ``quadfmu reproduce`` (its steps are subprocesses: a signal reaches them as
    :data:`orchestrator.study.verbs.CHILDREN` says)."""
    from orchestrator.study.verbs import new_out_dir, usage_error

    try:
        opts = options_from_args(ReproduceOptions, args)
    except ValueError as e:
        return usage_error(str(e))
    if opts.out is None:
        from dataclasses import replace

        opts = replace(opts, out=str(new_out_dir(resources.results_dir(), "reproduce")))
    return 1 if reproduce(opts) else 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help="the whole study (build, scenario, identification, Table 2, noise, mass, SARSA, "
             "a reduced robustness study) into one report.md",
    )
    add_options(p, ReproduceOptions)
    p.set_defaults(func=cmd_reproduce)
