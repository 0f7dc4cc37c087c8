"""README, "The two commands" (main job): ``quadfmu reproduce`` end to end, for real.

The whole study runs as a user would (a subprocess from the repository, every step a
real ``quadfmu`` sub-command on the FMUs it builds under ``--out``), reduced to fit a
test (``--t-end 3 --seeds 1 --refly 2``: 3 s flights, one RBF seed per preset, two
noise-on re-flights; 15 to 30 s on a 2-core machine instead of about 3 minutes). The
figures of a reduced run are not the README's; this module holds what does not depend on
the flight length: every step succeeds, ``report.md`` carries every step's section with
its figures linked to PNG files that exist, and the command "writes only under
``--out``".

That last claim is checked twice. Precisely: every Python process of the run (reproduce
and each sub-command, through a ``sitecustomize`` on ``PYTHONPATH``) logs, by an audit
hook, every file it opens for writing, creates, renames or removes; none may lie in the
repository (bytecode caches aside; what it writes elsewhere are temporary files and FMU
extractions in the system temp folder, removed again, and matplotlib's config folders,
which it creates if missing). Bluntly, for writes the hook cannot see (native
code): ``git status --porcelain --ignored`` and the ``results/`` folder are compared
before and after the run; this assumes nobody else edits the work tree meanwhile.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import textwrap
from pathlib import Path

import pytest

from orchestrator.study import reproduce as rp
from tests.claims.conftest import REPO, quadfmu

pytestmark = [pytest.mark.claims, pytest.mark.slow]

REDUCED = ("--t-end", "3", "--seeds", "1", "--refly", "2", "--study-runs", "1")
#: the same options as the verb reads them
OPTS = rp.ReproduceOptions(t_end=3.0, seeds=1, refly=2, study_runs=1)

#: the figures each step's report links (file names inside the step's folder)
FIGURES = {
    "paper": ("path3d.png", "position_errors.png", "euler_angles.png",
              "attitude_errors.png", "actuation.png"),
    "identify": ("iterations.png",),
    "compare": ("fig3_position_errors.png", "fig5_attitude.png", "fig6_attitude_errors.png",
                "fig7_noise_attitude_errors.png"),
    "compare-mass20": ("fig3_position_errors.png", "fig5_attitude.png",
                       "fig6_attitude_errors.png"),
    "tune": ("fig8_mae.png",),
    "sweep": ("box_rms_ex.png", "box_rms_ez.png", "box_saturated_steps_after_1s.png"),
}


#: installed in every Python process of the run: logs the paths it writes to (one file per
#: process, opened before the hook so that logging is not itself logged), then hands on to
#: any sitecustomize it shadows
SITECUSTOMIZE = textwrap.dedent(r"""
    import os, sys
    _dir = os.path.dirname(os.path.abspath(__file__))
    _fd = os.open(os.path.join(os.environ["QUADFMU_WRITE_LOG"], f"{os.getpid()}.log"),
                  os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    _WRITE = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND

    def _log(event, path, dir_fd=None):
        if not isinstance(path, (str, bytes, os.PathLike)):
            return
        p = os.fsdecode(path)
        if dir_fd is not None and not os.path.isabs(p):  # relative to an open directory
            try:
                p = os.path.join(os.readlink(f"/proc/self/fd/{dir_fd}"), p)
            except OSError:
                p = f"<dir fd {dir_fd}>/{p}"
        p = os.path.abspath(p)
        os.write(_fd, f"{event}\t{p}\n".encode("utf-8", "surrogateescape"))

    def _hook(event, args):
        if event == "open":
            path, mode, flags = args
            if (isinstance(mode, str) and any(c in mode for c in "wax+")) or (
                    mode is None and isinstance(flags, int) and flags & _WRITE):
                _log(event, path)
        elif event in ("os.rename", "os.replace", "os.link"):  # src, dst, src_dir_fd, dst_dir_fd
            _log(event, args[0], args[2])
            _log(event, args[1], args[3])
        elif event == "os.symlink":  # src, dst, dir_fd
            _log(event, args[1], args[2])
        elif event in ("os.remove", "os.rmdir", "shutil.rmtree"):  # path, dir_fd
            _log(event, args[0], args[1])
        elif event in ("os.mkdir", "os.chmod"):  # path, mode, dir_fd
            _log(event, args[0], args[2])
        elif event == "os.utime":  # path, times, ns, dir_fd
            _log(event, args[0], args[3])
        elif event == "os.truncate":
            _log(event, args[0])

    sys.addaudithook(_hook)
    sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _dir]
    del sys.modules["sitecustomize"]
    try:
        import sitecustomize  # noqa: F401  (the one this file shadows, if any)
    except ImportError:
        pass
""")


def _written_paths(log_dir: Path) -> dict[str, set[str]]:
    """Every path a process of the run wrote to, by process id."""
    out = {}
    for f in log_dir.glob("*.log"):
        out[f.stem] = {line.split("\t", 1)[1] for line in f.read_text().splitlines()}
    return out


def _work_tree_state() -> list[str]:
    """``git status --porcelain --ignored`` without bytecode caches (Python writes those
    wherever it imports a module; they are not outputs of the command)."""
    proc = subprocess.run(["git", "status", "--porcelain", "--ignored", "--untracked-files=all"],
                          cwd=REPO, capture_output=True, text=True, check=True)
    return sorted(line for line in proc.stdout.splitlines()
                  if "__pycache__" not in line and not line.endswith(".pyc"))


def _results_state() -> list[str] | None:
    results = REPO / "results"
    if not results.exists():
        return None
    return sorted(str(p.relative_to(results)) for p in results.rglob("*"))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    parent = tmp_path_factory.mktemp("reproduce")
    out = parent / "out"
    hook = tmp_path_factory.mktemp("write_hook")
    (hook / "sitecustomize.py").write_text(SITECUSTOMIZE)
    log_dir = tmp_path_factory.mktemp("write_log")
    path = os.pathsep.join(p for p in (str(hook), os.environ.get("PYTHONPATH")) if p)
    tree, results = _work_tree_state(), _results_state()
    with pytest.MonkeyPatch.context() as mp:  # inherited by every sub-process of the run
        mp.setenv("PYTHONPATH", path)
        mp.setenv("QUADFMU_WRITE_LOG", str(log_dir))
        proc = quadfmu("reproduce", "--out", out, *REDUCED, timeout=600)
    return {
        "proc": proc, "out": out, "parent": parent, "writes": _written_paths(log_dir),
        "tree": (tree, _work_tree_state()), "results": (results, _results_state()),
    }


def test_every_step_ok(run):
    proc, out = run["proc"], run["out"]
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    names = ["build", *(s.name for s in rp.steps(out, OPTS))]
    assert [k for k in summary if k != "total_wall_s"] == names
    assert all(summary[n]["exit"] == 0 for n in names), summary
    report = (out / "report.md").read_text()
    for n in names:
        assert re.search(rf"^\| {re.escape(n)} \| ok \| \d+ \|$", report, re.M), n
    assert "FAILED" not in report and "(no report" not in report


def test_report_names_the_reduced_run(run):
    report = (run["out"] / "report.md").read_text()
    assert (f"`quadfmu reproduce --out {run['out']} --seeds 1 --t-end 3 --refly 2 "
            "--study-runs 1`") in report
    assert "**Reduced run**" in report and "not the README's" in report
    # and every step was given the reduced options
    logs = {n: (run["out"] / f"{n}.log") for n in FIGURES}
    assert all(p.is_file() for p in logs.values())
    assert "--t-end 3" in run["proc"].stderr and "--t1 3" in run["proc"].stderr
    assert "--refly 2" in run["proc"].stderr


def _sections(report: str) -> dict[str, str]:
    """Top-level ``## `` sections of report.md, by title."""
    parts = re.split(r"^## (?!#)(.+)$", report, flags=re.M)
    return {parts[i].strip(): parts[i + 1] for i in range(1, len(parts), 2)}


def test_each_section_present_with_its_figures_linked_and_existing(run):
    out = run["out"]
    report = (out / "report.md").read_text()
    sections = _sections(report)
    steps = rp.steps(out, OPTS)
    assert list(sections) == [s.title for s in steps]
    for st in steps:
        body = sections[st.title]
        links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", body)
        for fig in FIGURES[st.name]:
            assert f"{st.name}/{fig}" in links, f"section {st.name!r} does not link {fig}"
        for link in links:  # every image link resolves, relative to report.md
            target = out / link
            assert target.is_file() and target.stat().st_size > 0, f"{st.name}: {link}"
            assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", link
        # the sub-report itself is embedded, its headings demoted below the section's
        assert (out / st.name / st.report).is_file()
        assert re.search(r"^### ", body, re.M), f"section {st.name!r}: no sub-report heading"
    # the figures of the paper's run and the identification are in their sections
    assert "| e_x |" in sections[steps[0].title]
    assert "Physics check" in sections[steps[1].title]


def test_no_process_of_the_run_writes_into_the_repository(run):
    writes = run["writes"]
    out = str(run["out"])
    # the hook ran in reproduce and in each sub-command (build + 6 steps), and saw the
    # outputs: were it blind, this test could not fail
    under_out = {pid for pid, paths in writes.items() if any(p.startswith(out) for p in paths)}
    assert len(under_out) >= 1 + 1 + len(FIGURES), sorted(writes)
    assert any(p == f"{out}/report.md" for paths in writes.values() for p in paths)
    repo = str(REPO) + os.sep
    stray = sorted({p for paths in writes.values() for p in paths
                    if p.startswith(repo) and "__pycache__" not in p})
    assert not stray, "written inside the repository:\n" + "\n".join(stray)


def test_work_tree_and_results_unchanged(run):
    before, after = run["tree"]
    assert after == before, (
        "the git work tree changed:\n"
        + "\n".join(f"+ {x}" for x in sorted(set(after) - set(before)))
        + "\n" + "\n".join(f"- {x}" for x in sorted(set(before) - set(after))))
    r_before, r_after = run["results"]
    assert r_after == r_before, "reproduce wrote under results/"
    assert [p.name for p in run["parent"].iterdir()] == ["out"]  # nothing beside --out
    assert (run["out"] / "fmus" / "QuadrotorPlant.fmu").is_file()  # its own build
