"""The ``quadfmu tune`` verb: its flags (generated from the options dataclasses of
:mod:`orchestrator.study.tune.options`) and the command."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from orchestrator.cosim.files import atomic_write_json
from orchestrator.resources import shown, source_tree_refusal
from orchestrator.study.executor import check_scheduler
from orchestrator.study.tune.options import (
    CHANNELS,
    PAPER_REDUCTION,
    RATE_OF,
    TUNED_PATH,
    SarsaOptions,
    TuneCommand,
    TuneSettings,
)
from orchestrator.study.tune.run import refly_only, run
from orchestrator.study.tune.state import JSON_LAYOUT
from orchestrator.study.verbs import (
    RESULTS,
    add_options,
    given_options,
    new_out_dir,
    options_from_args,
    parse_sets,
    usage_error,
)


def _options(args, cmd: TuneCommand) -> SarsaOptions:
    """The learning options the flags give (thresholds read from their file)."""
    if cmd.thresholds_file:
        text = Path(cmd.thresholds_file).read_text()
        return options_from_args(SarsaOptions, args, thresholds=tuple(json.loads(text).items()))
    return options_from_args(SarsaOptions, args)


def _settings(args) -> dict:
    """The flight settings the flags give, as ``config.json`` stores them."""
    given = given_options(TuneSettings, args)
    if "params" in given:
        given["params"] = parse_sets(given["params"])
    return TuneSettings(**given).to_json()


def _resumed(args, out: Path) -> tuple[SarsaOptions, dict]:
    """The stored run's options and settings; a larger ``--episodes`` extends the run.

    Raises
    ------
    ValueError
        When a learning flag given differs from the stored run, or ``--episodes`` is
        below the stored count.
    """
    stored = json.loads((out / "config.json").read_text(encoding="utf-8"))
    stored_opts = SarsaOptions.from_json(stored["options"])
    given = given_options(SarsaOptions, args)
    clash = [k for k, v in given.items() if k != "episodes" and getattr(stored_opts, k) != v]
    if clash:
        raise ValueError(f"--resume: {', '.join(clash)} differ from the stored run in {out}")
    episodes = given.get("episodes", stored_opts.episodes)
    if episodes < stored_opts.episodes:
        raise ValueError(f"--resume: --episodes {episodes} is below the stored run's "
                         f"{stored_opts.episodes}")
    options = replace(stored_opts, episodes=episodes)
    stored["options"] = options.to_json()
    atomic_write_json(out / "config.json", stored, **JSON_LAYOUT)
    return options, stored["settings"]


def _report(s: dict, cmd: TuneCommand, out: Path) -> None:
    """The verb's lines on stdout."""
    files = ["tune.md", "tuned.json", "summary.json", "learning_curve.png", "fig8_mae.png"]
    print(f"wrote {out}/" + ", ".join(f for f in files if (out / f).exists()))
    print("tuned " + ", ".join(f"{k} {v:g}" for k, v in s["tuned"]["gains"].items()))
    for c in CHANNELS:
        print(f"{c}/{RATE_OF[c]}: S {s['original']['S'][c]:.4f} -> {s['tuned']['S'][c]:.4f} "
              f"({s['reduction'][c]:+.2f} %; paper {PAPER_REDUCTION[c]:+.2f} %)")
    print(f"wall time {s['wall_time_s']:.0f} s")
    if cmd.update_defaults:
        print(f"wrote {shown(TUNED_PATH)}: the copy `quadfmu reproduce` re-flies")


def cmd_tune(args, stop=None) -> int:
    """Run ``quadfmu tune``; returns the exit code (2 for a usage error)."""
    try:
        cmd = options_from_args(TuneCommand, args)
        options, settings = _options(args, cmd), _settings(args)
        check_scheduler(cmd.scheduler)  # before anything is written
        if cmd.resume and not cmd.out:
            raise ValueError("--resume needs --out (the folder of the run to continue)")
        if cmd.refly_only and (cmd.resume or cmd.update_defaults):
            raise ValueError("--refly-only learns nothing: it takes neither --resume nor "
                         "--update-defaults")
        refusal = cmd.update_defaults and source_tree_refusal(
            "--update-defaults", f"the tuned gains are written to --out DIR/tuned.json "
            f"without it (the installed {TUNED_PATH.name} stays as shipped)")
        if refusal:
            raise ValueError(refusal)
        out = Path(cmd.out) if cmd.out else new_out_dir(RESULTS, "tune")
        if cmd.resume and (out / "config.json").exists():
            options, settings = _resumed(args, out)
        if cmd.refly_only:
            committed = json.loads(TUNED_PATH.read_text(encoding="utf-8"))
            s = refly_only(out, options, settings, committed, workers=cmd.workers,
                           scheduler=cmd.scheduler, stop=stop)
        else:
            s = run(out, options, settings, workers=cmd.workers, resume=cmd.resume, stop=stop,
                    update_defaults=cmd.update_defaults, scheduler=cmd.scheduler)
    except (ValueError, RuntimeError, OSError) as e:
        return usage_error(str(e))
    _report(s, cmd, out)
    return 0


def register(subparsers) -> None:
    """Add the ``tune`` verb."""
    p = subparsers.add_parser(
        "tune", help="SARSA tuning of the attitude MFISMC's k1 and tau (paper §3.2, §4)",
        description="SARSA tuning of k1 and tau per attitude channel (docs/experiments.md, "
                    "SARSA). Writes Q-tables, episode logs and best parameters after every "
                    "episode; --resume continues an interrupted run with the same result.",
    )
    for cls in (TuneSettings, SarsaOptions, TuneCommand):
        add_options(p, cls)
    p.set_defaults(func=cmd_tune)
