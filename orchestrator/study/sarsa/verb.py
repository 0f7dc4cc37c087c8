"""The ``quadfmu tune`` verb: its arguments and the command."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from orchestrator.cosim.files import atomic_write_json
from orchestrator.study.common import PAPER_ASSEMBLY
from orchestrator.study.sarsa.options import (
    CHANNELS,
    PAPER_REDUCTION,
    RATE_OF,
    TUNED_PATH,
    SarsaOptions,
)
from orchestrator.study.sarsa.run import refly_only, tune
from orchestrator.study.sarsa.state import JSON_LAYOUT

_OPTION_FLAGS = ("episodes", "agents", "seed", "alpha", "gamma", "epsilon", "epsilon_decay",
                 "epsilon_min", "k1_floor", "tau_floor")


def _options_from_args(args) -> SarsaOptions:
    kw = {k: getattr(args, k) for k in _OPTION_FLAGS if getattr(args, k) is not None}
    if args.thresholds:
        kw["thresholds"] = tuple(json.loads(Path(args.thresholds).read_text()).items())
    return SarsaOptions(**kw)


def _settings_from_args(args) -> dict:
    from orchestrator.study.verbs import parse_sets

    return {
        "assembly": str(Path(args.assembly).resolve()),
        "fmu_dir": str(Path(args.fmu_dir).resolve()) if args.fmu_dir else None,
        "t1": 20.0 if args.t1 is None else float(args.t1),
        "params": parse_sets(args.set),
        "learn_noise": bool(args.noise),
        "noise_std": 0.005 if args.noise_std is None else float(args.noise_std),
        "noise_std_rate": 0.0 if args.noise_std_rate is None else float(args.noise_std_rate),
        "refly": 5 if args.refly is None else int(args.refly),
    }


def cmd_tune(args) -> int:
    from orchestrator.study.common import REPO as _REPO
    from orchestrator.study.verbs import new_out_dir, usage_error

    try:
        options = _options_from_args(args)
        settings = _settings_from_args(args)
    except (ValueError, OSError) as e:
        return usage_error(str(e))
    if args.resume and not args.out:
        return usage_error("--resume needs --out (the folder of the run to continue)")
    out = Path(args.out) if args.out else new_out_dir(_REPO / "results", "tune")
    if args.resume and (out / "config.json").exists():
        # the stored run's options stand; a larger --episodes extends it
        stored = json.loads((out / "config.json").read_text(encoding="utf-8"))
        stored_opts = SarsaOptions.from_json(stored["options"])
        given = {k: getattr(args, k) for k in _OPTION_FLAGS if getattr(args, k) is not None}
        clash = [k for k, v in given.items() if k != "episodes" and getattr(stored_opts, k) != v]
        if clash:
            return usage_error(f"--resume: {', '.join(clash)} differ from the stored run in {out}")
        if args.episodes is not None and args.episodes < stored_opts.episodes:
            return usage_error(f"--resume: --episodes {args.episodes} is below the stored run's "
                        f"{stored_opts.episodes}")
        options = replace(stored_opts, episodes=args.episodes or stored_opts.episodes)
        settings = stored["settings"]
        stored["options"] = options.to_json()
        atomic_write_json(out / "config.json", stored, **JSON_LAYOUT)
    try:
        if args.refly_only:
            if args.resume or args.update_defaults:
                return usage_error("--refly-only learns nothing: it takes neither --resume nor "
                            "--update-defaults")
            committed = json.loads(TUNED_PATH.read_text(encoding="utf-8"))
            s = refly_only(out, options, settings, committed, workers=args.workers)
        else:
            s = tune(out, options, settings, workers=args.workers, resume=args.resume,
                     update_defaults=args.update_defaults)
    except (ValueError, RuntimeError, OSError) as e:
        return usage_error(str(e))
    print(f"wrote {out}/tune.md, tuned.json, summary.json, learning_curve.png, fig8_mae.png")
    print("tuned " + ", ".join(f"{k} {v:g}" for k, v in s["tuned"]["gains"].items()))
    for c in CHANNELS:
        print(f"{c}/{RATE_OF[c]}: S {s['original']['S'][c]:.4f} -> {s['tuned']['S'][c]:.4f} "
              f"({s['reduction'][c]:+.2f} %; paper {PAPER_REDUCTION[c]:+.2f} %)")
    print(f"wall time {s['wall_time_s']:.0f} s")
    if args.update_defaults:
        print(f"wrote {TUNED_PATH.relative_to(_REPO)}: the copy `quadfmu reproduce` re-flies")
    return 0


def register(subparsers) -> None:
    """Add the ``tune`` verb."""
    d = SarsaOptions()
    p = subparsers.add_parser(
        "tune", help="SARSA tuning of the attitude MFISMC's k1 and tau (paper §3.2, §4)",
        description="SARSA tuning of k1 and tau per attitude channel (docs/experiments.md, "
                    "SARSA). Writes Q-tables, episode logs and best parameters after every "
                    "episode; --resume continues an interrupted run with the same result.",
    )
    p.add_argument("--assembly", default=str(PAPER_ASSEMBLY), help="assembly file")
    p.add_argument("--fmu-dir", default=None, help="FMU folder (default: the assembly's)")
    p.add_argument("--t1", type=float, default=None, help="episode length T1, s (default 20)")
    p.add_argument("--episodes", type=int, default=None,
                   help=f"episodes per agent (default {d.episodes})")
    p.add_argument("--agents", type=int, default=None,
                   help=f"independently seeded agents (default {d.agents})")
    p.add_argument("--workers", type=int, default=None,
                   help="processes (default: one per agent, at most the CPU count)")
    p.add_argument("--seed", type=int, default=None, help=f"base seed (default {d.seed})")
    p.add_argument("--alpha", type=float, default=None, help=f"learning rate (default {d.alpha})")
    p.add_argument("--gamma", type=float, default=None, help=f"discount (default {d.gamma})")
    p.add_argument("--epsilon", type=float, default=None,
                   help=f"initial exploration (default {d.epsilon})")
    p.add_argument("--epsilon-decay", type=float, default=None,
                   help=f"factor on epsilon per episode (default {d.epsilon_decay})")
    p.add_argument("--epsilon-min", type=float, default=None,
                   help=f"floor of epsilon (default {d.epsilon_min})")
    p.add_argument("--k1-floor", type=float, default=None,
                   help=f"k1 kept >= this (default {d.k1_floor})")
    p.add_argument("--tau-floor", type=float, default=None,
                   help=f"tau kept >= this (default {d.tau_floor})")
    p.add_argument("--thresholds", default=None,
                   help="JSON file {error: [thresholds]} overriding the paper's (deg, deg/s)")
    p.add_argument("--noise", action="store_true", help="learn with measurement noise on")
    p.add_argument("--noise-std", type=float, default=None,
                   help="plant noise_std for noisy flights, rad (default 0.005)")
    p.add_argument("--noise-std-rate", type=float, default=None,
                   help="plant noise_std_rate for noisy flights, rad/s (default 0)")
    p.add_argument("--refly", type=int, default=None,
                   help="noise-on re-flights of the original and tuned sets (default 5)")
    p.add_argument("--set", action="append", metavar="COMP.VAR=VALUE",
                   help="base parameter override for every flight (repeatable)")
    p.add_argument("--out", default=None, help="run folder (default: new folder in results/)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--refly-only", action="store_true",
                   help="learn nothing: re-fly the original and the committed tuned gains "
                        "(noise off, then noise on) and report them like a tuning run")
    p.add_argument("--update-defaults", action="store_true",
                   help="also write src/controller_fmu/data/mfismc_tuned.json (the copy "
                        "`quadfmu reproduce` re-flies)")
    p.set_defaults(func=cmd_tune)
