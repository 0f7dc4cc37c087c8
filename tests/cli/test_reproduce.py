"""`quadfmu reproduce`: what the real end-to-end run (tests/claims/test_reproduce_real.py,
the default study reduced) does not reach: the steps of ``--full``, the reduced options
given to every step, and the report of a failed step (sub-commands faked)."""

from __future__ import annotations

from pathlib import Path

from orchestrator.study import reproduce as rp


def test_default_refiles_committed_results_and_full_relearns(tmp_path):
    default = [s.name for s in rp.steps(tmp_path, rp.ReproduceOptions())]
    full = [s.name for s in rp.steps(tmp_path, rp.ReproduceOptions(full=True))]
    assert default == ["paper", "identify", "compare", "compare-mass20", "tune", "sweep"]
    assert "tune-baselines" in full and "tune-baselines" not in default
    by = {s.name: s for s in rp.steps(tmp_path, rp.ReproduceOptions())}
    assert "--refly-only" in by["tune"].argv
    full_steps = rp.steps(tmp_path, rp.ReproduceOptions(full=True))
    assert "--update-defaults" not in sum((s.argv for s in full_steps), ())
    # every step flies the fresh build
    for s in rp.steps(tmp_path, rp.ReproduceOptions(full=True, seeds=2)):
        assert s.argv[s.argv.index("--fmu-dir") + 1] == str(tmp_path / "fmus")


def test_reduced_options_reach_every_flight_length(tmp_path):
    flag = {"simulate": "--t-end", "identify": "--t1", "tune-baselines": "--t-end",
            "compare": "--t-end", "tune": "--t1", "sweep": "--t-end"}
    for full in (False, True):
        for s in rp.steps(tmp_path, rp.ReproduceOptions(full=full, seeds=1, t_end=4.5, refly=2,
                                                                study_runs=2)):
            verb = s.argv[0]
            assert s.argv[s.argv.index(flag[verb]) + 1] == "4.5", s.argv
            if verb == "compare":
                assert s.argv[s.argv.index("--seeds") + 1] == "1"
            if verb == "tune":
                assert s.argv[s.argv.index("--refly") + 1] == "2"
            if verb == "sweep":
                assert s.argv[s.argv.index("--runs") + 1] == "2"
        # without them every verb keeps its own defaults (the README's study)
        for s in rp.steps(tmp_path, rp.ReproduceOptions(full=full)):
            assert "--t-end" not in s.argv and "--t1" not in s.argv and "--refly" not in s.argv


def test_report_marks_a_failed_step(tmp_path, monkeypatch):
    calls = []

    def fake_run(argv, cwd, log_path):
        calls.append(argv)
        if argv[0] != "build":
            out = Path(argv[argv.index("--out") + 1])
            out.mkdir(parents=True, exist_ok=True)
            if argv[0] != "identify":  # let one step fail
                name = {"simulate": "report.md", "compare": "report.md", "tune": "tune.md",
                        "sweep": "report.md"}
                (out / name[argv[0]]).write_text(f"# {argv[0]}\n\n![fig](fig.png)\n")
        return (0 if argv[0] != "identify" else 3), 1.0

    monkeypatch.setattr(rp, "_run", fake_run)
    failed = rp.reproduce(rp.ReproduceOptions(out=str(tmp_path / "r"), seeds=1))
    assert failed == 1
    text = (tmp_path / "r" / "report.md").read_text()
    assert "| identify | FAILED |" in text and "| compare | ok |" in text
    assert "(no report: the step failed, see `identify.log`)" in text
    summary = (tmp_path / "r" / "summary.json").read_text()
    assert '"exit": 3' in summary
    assert calls[0][:2] == ("build", "--out")
    assert len(calls) == 7  # a failed step does not stop the study


def test_reduced_options_are_validated_before_anything_is_written(tmp_path, capsys):
    from orchestrator import cli

    for argv in (["--t-end", "0"], ["--seeds", "0"], ["--refly", "0"], ["--study-runs", "0"]):
        assert cli.main(["reproduce", "--out", str(tmp_path / "r"), *argv]) == 2, argv
        assert "must be" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
