"""A whole tuning run: the original flight, the agents, the final choice and the
noise-on re-flights; also the re-flight of a given set without learning."""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write_json
from orchestrator.resources import shown
from orchestrator.study.common import log
from orchestrator.study.executor import Executor, default_workers
from orchestrator.study.tune.flight import (
    AgentJob,
    FlightEnv,
    agent_job,
    learning_flight_job,
    make_env,
    original_gains,
    reduction,
    refly_job,
    refly_seeds,
    summarise_spread,
)
from orchestrator.study.tune.learn import episode_seed, final_choice
from orchestrator.study.tune.options import (
    CHANNELS,
    PAPER_REDUCTION,
    TUNED_PATH,
    SarsaOptions,
    gain_names,
)
from orchestrator.study.tune.report import plot_fig8, plot_learning, write_report
from orchestrator.study.tune.state import (
    JSON_LAYOUT,
    Baseline,
    channel_sums,
    load_agent,
    total,
)


def evaluate(out: Path, env, baseline: Baseline, chosen: Mapping, chosen_from: str,
             options: SarsaOptions, settings: Mapping, logs: Sequence, ex: Executor) -> dict:
    """Re-fly the original and the chosen set with noise on (on ``ex``, in input order);
    the summary and figures.

    Shared by a tuning run and by ``--refly-only`` (``logs`` empty: no learning).
    """
    tuned = {k: float(chosen["gains"][k]) for k in gain_names()}
    cands = [e for lg in logs for e in lg]
    seeds = refly_seeds(options.seed, settings["refly"])
    items = [(env, g, s) for g in (baseline.gains, tuned) for s in seeds]
    log(f"tune: re-flying the original and the tuned set with noise on, seeds {seeds}")
    runs = ex.map(refly_job, items) if items else []
    n = len(seeds)
    nb, na = runs[:n], runs[n:]
    paired = {}
    ok = [(x, y) for x, y in zip(nb, na, strict=True)
          if not isinstance(x, str) and not isinstance(y, str)]
    if ok:
        for c in CHANNELS:
            ch = np.array([reduction(channel_sums(x)[c], channel_sums(y)[c]) for x, y in ok])
            paired[c] = {"mean": float(ch.mean()),
                         "sd": float(ch.std(ddof=1)) if ch.size > 1 else 0.0}
    s_after = channel_sums(chosen["mae"])
    summary = {
        "assembly": settings["assembly"], "t1": settings["t1"],
        "learn_noise": settings["learn_noise"], "options": options.to_json(),
        "episodes": options.episodes, "flights": sum(len(lg) for lg in logs) + 1,
        "failed_flights": sum(1 for e in cands if e["failed"]),
        "chosen_from": chosen_from,
        "original": {"gains": dict(baseline.gains), "mae": dict(baseline.mae), "S": baseline.S},
        "tuned": {"gains": tuned, "mae": dict(chosen["mae"]), "S": s_after},
        "reduction": {c: reduction(baseline.S[c], s_after[c]) for c in CHANNELS},
        "paper_reduction": PAPER_REDUCTION,
        "noise": {"noise_std": settings["noise_std"], "noise_std_rate": settings["noise_std_rate"],
                  "seeds": seeds, "original": summarise_spread(nb), "tuned": summarise_spread(na),
                  "paired_change": paired, "runs_original": nb, "runs_tuned": na},
    }
    if logs:
        plot_learning(logs, baseline, out / "learning_curve.png")
    plot_fig8(baseline.mae, chosen["mae"], summary["noise"]["original"],
              summary["noise"]["tuned"], out / "fig8_mae.png")
    return summary


def refly_only(out: Path, options: SarsaOptions, settings: Mapping, tuned: Mapping,
               workers: int | None = None, scheduler: str | None = None,
               stop=None) -> dict:
    """No learning: fly the original and a given tuned set (the committed copy by default)
    noise off, then re-fly both with noise on; same report as a tuning run.

    The flights run on an :class:`~orchestrator.study.executor.Executor` of ``workers``
    processes (default: one per core, at most 8; 1: in this process) or on the Dask
    ``scheduler`` given; ``stop`` is the caller's stop object (flights in this process).
    """
    t_start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env = make_env(settings)
    gains = original_gains(env.flight, env.attitude)
    seed = episode_seed(options.seed, 0)
    with Executor(workers=workers or default_workers(), scheduler=scheduler, stop=stop) as ex:
        runs = ex.map(learning_flight_job, [(env, gains, seed), (env, dict(tuned), seed)])
        for name, r in zip(("original", "tuned"), runs, strict=True):
            if isinstance(r, str):
                raise RuntimeError(f"the {name} parameters do not fly: {r}")
        baseline = Baseline(gains=gains, mae=runs[0])
        chosen = {"gains": dict(tuned), "mae": runs[1], "S": channel_sums(runs[1])}
        summary = evaluate(out, env, baseline, chosen, "the committed tuned gains "
                           f"({shown(TUNED_PATH)}), re-flown",
                           replace(options, episodes=0), settings, [], ex)
    summary["wall_time_s"] = time.perf_counter() - t_start
    atomic_write_json(out / "summary.json", summary, **JSON_LAYOUT)
    atomic_write_json(out / "tuned.json", dict(tuned), **JSON_LAYOUT)
    write_report(out, summary)
    return summary


def _open_run(out: Path, options: SarsaOptions, settings: Mapping, resume: bool) -> None:
    """Create the run folder and its ``config.json``; a resumed run's must match."""
    cfg_path = out / "config.json"
    config = {"options": options.to_json(), "settings": dict(settings)}
    if resume:
        if not cfg_path.exists():
            raise ValueError(f"--resume: no config.json in {out}")
        stored = json.loads(cfg_path.read_text(encoding="utf-8"))
        if stored != json.loads(json.dumps(config)):
            raise ValueError(f"--resume: the options differ from the run stored in {out}: "
                             "pass the same options (a larger --episodes is allowed)")
    elif cfg_path.exists():
        raise ValueError(f"{out} already holds a run: use --resume or another --out")
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(cfg_path, config, **JSON_LAYOUT)


def _original(out: Path, env: FlightEnv, options: SarsaOptions) -> Baseline:
    """The original parameters and their MAEs (flown once, then read from original.json)."""
    base_path = out / "original.json"
    if base_path.exists():
        baseline = Baseline.from_json(json.loads(base_path.read_text(encoding="utf-8")))
    else:
        gains = original_gains(env.flight, env.attitude)
        log(f"tune: flying the original parameters {gains}")
        res = env(gains, episode_seed(options.seed, 0))
        if isinstance(res, str):
            raise RuntimeError(f"the original parameters do not fly: {res}")
        baseline = Baseline(gains=gains, mae=res)
        atomic_write_json(base_path, baseline.to_json(), **JSON_LAYOUT)
    log("tune: original S = " + ", ".join(f"{c} {baseline.S[c]:.4f}" for c in CHANNELS)
        + f" (total {total(baseline.S):.4f})")
    return baseline


def _choose(out: Path, baseline: Baseline, logs: Sequence) -> tuple[dict, str]:
    """The final choice over every agent's episodes; writes ``tuned.json`` and ``best.json``.

    Returns the chosen set and where it came from.
    """
    orig = {"gains": dict(baseline.gains), "S": baseline.S, "mae": dict(baseline.mae)}
    chosen = final_choice(orig, [e for lg in logs for e in lg])
    if chosen is orig:
        chosen_from = "the original parameters (no evaluated set beat them in every channel)"
    else:
        chosen_from = f"agent {chosen['agent']}, episode {chosen['episode']}"
    tuned = {k: float(chosen["gains"][k]) for k in gain_names()}
    atomic_write_json(out / "tuned.json", tuned, **JSON_LAYOUT)
    atomic_write_json(out / "best.json", {"chosen_from": chosen_from, "gains": tuned,
                                          "S": chosen["S"], "mae": chosen["mae"]},
                      **JSON_LAYOUT)
    return chosen, chosen_from


def run(out: Path, options: SarsaOptions, settings: Mapping, workers: int | None = None,
        resume: bool = False, update_defaults: bool = False,
        scheduler: str | None = None, stop=None) -> dict:
    """The whole tuning run of ``quadfmu tune`` (also used by the tests); returns the
    summary dict.

    Parameters
    ----------
    out : Path
        Run folder (created); holds config, baseline, agents' states and results.
    options : SarsaOptions
    settings : Mapping
        Assembly, FMU folder, T1, base overrides, noise and re-flight settings
        (:meth:`TuneSettings.to_json <orchestrator.study.tune.options.TuneSettings.to_json>`).
    workers : int, optional
        Processes of the :class:`~orchestrator.study.executor.Executor` that runs the
        agents and the re-flights (default: one per agent, at most the CPU count; 1: in
        this process).
    resume : bool
        Continue the run stored in ``out`` (its config must match).
    update_defaults : bool
        Also write the committed :data:`TUNED_PATH`.
    scheduler : str, optional
        Address of a running Dask scheduler to run them on instead (its workers must
        see ``out`` and the FMUs at the same paths).
    stop : StopFlag, optional
        The caller's stop object, read by every flight in this process.
    """
    t_start = time.perf_counter()
    out = Path(out)
    _open_run(out, options, settings, resume)
    env = make_env(settings)
    baseline = _original(out, env.with_stop(stop), options)

    workers = min(options.agents, default_workers()) if workers is None else workers
    jobs = [AgentJob(str(out), options, baseline, i, env) for i in range(options.agents)]
    with Executor(workers=workers, scheduler=scheduler, stop=stop) as ex:
        ex.map(agent_job, jobs)
        logs = [load_agent(out, i).log for i in range(options.agents)]
        chosen, chosen_from = _choose(out, baseline, logs)
        summary = evaluate(out, env, baseline, chosen, chosen_from, options, settings, logs,
                           ex)
    summary["resumed"] = bool(resume)
    if update_defaults:
        atomic_write_json(TUNED_PATH, {k: float(chosen["gains"][k]) for k in gain_names()},
                          **JSON_LAYOUT)
        summary["updated_defaults"] = shown(TUNED_PATH)
    summary["wall_time_s"] = time.perf_counter() - t_start
    atomic_write_json(out / "summary.json", summary, **JSON_LAYOUT)
    write_report(out, summary)
    return summary
