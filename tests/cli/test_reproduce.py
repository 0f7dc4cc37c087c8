"""`quadfmu reproduce`: the steps it runs and the report it assembles (sub-commands faked;
each real sub-command has its own tests)."""

from __future__ import annotations

from pathlib import Path

from orchestrator.experiments import reproduce as rp


def test_default_refiles_committed_results_and_full_relearns(tmp_path):
    default = [s.name for s in rp.steps(tmp_path, full=False, seeds=3)]
    full = [s.name for s in rp.steps(tmp_path, full=True, seeds=3)]
    assert default == ["paper", "identify", "compare", "compare-mass20", "tune"]
    assert "tune-baselines" in full and "tune-baselines" not in default
    by = {s.name: s for s in rp.steps(tmp_path, full=False, seeds=3)}
    assert "--refly-only" in by["tune"].argv
    assert "--update-defaults" not in sum((s.argv for s in rp.steps(tmp_path, True, 3)), ())
    for s in rp.steps(tmp_path, full=True, seeds=2):  # every step flies the fresh build
        assert s.argv[s.argv.index("--fmu-dir") + 1] == str(tmp_path / "fmus")


def test_report_collects_every_step_and_marks_failures(tmp_path, monkeypatch):
    calls = []

    def fake_run(argv, cwd, log_path):
        calls.append(argv)
        if argv[0] != "build":
            out = Path(argv[argv.index("--out") + 1])
            out.mkdir(parents=True, exist_ok=True)
            if argv[0] != "identify":  # let one step fail
                name = {"simulate": "report.md", "compare": "report.md", "tune": "tune.md"}
                (out / name[argv[0]]).write_text(f"# {argv[0]}\n\n![fig](fig.png)\n")
        return (0 if argv[0] != "identify" else 3), 1.0

    monkeypatch.setattr(rp, "_run", fake_run)
    failed = rp.reproduce(tmp_path / "r", full=False, seeds=1)
    assert failed == 1
    text = (tmp_path / "r" / "report.md").read_text()
    assert "| identify | FAILED |" in text and "| compare | ok |" in text
    assert "![fig](compare/fig.png)" in text  # sub-report links point into its folder
    assert "## # simulate" not in text and "### simulate" in text
    assert calls[0][:2] == ("build", "--out")
