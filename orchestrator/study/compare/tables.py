"""The tables of ``quadfmu compare``: rows from the flights' results.

Table 2 (:func:`table2_rows`: RMS errors beside the paper's, effort, chattering, the ASMC
network's estimate; mean ± sd over RBF seeds), the attitude comparison and the noise case
(:func:`attitude_rows`), and the baseline gains the flown FMUs declare
(:func:`baseline_gains_flown`). Writing them is :mod:`~orchestrator.study.compare.report`'s.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from orchestrator.study.compare.options import (
    ANGLES,
    AXES,
    CONTROLLERS,
    PAPER_KEY,
    STEADY_AFTER,
    CompareOptions,
)


def mean_sd(values: Sequence[float]) -> tuple[float, float | None]:
    """Mean and sample standard deviation (None for one value); NaNs propagate."""
    v = np.asarray(values, float)
    if v.size == 0:
        return math.nan, None
    if v.size == 1:
        return float(v[0]), None
    return float(np.mean(v)), float(np.std(v, ddof=1))


def ranking(values: Mapping[str, float]) -> list[str]:
    """Keys sorted by value, best (smallest) first; NaNs last."""
    return sorted(values, key=lambda k: (math.isnan(values[k]), values[k]))



def table2_rows(results: Sequence[Mapping]) -> list[dict]:
    """Table 2's rows: one per controller flown in the ``table`` group (seeds pooled)."""
    from orchestrator.study.report import PAPER_TABLE2

    rows = []
    keys = [k for k in CONTROLLERS if any(r["key"] == k and r["group"] == "table"
                                          for r in results)]
    for key in keys:
        rs = [r for r in results if r["key"] == key and r["group"] == "table"]
        ok = [r for r in rs if "metrics" in r]
        row = {"controller": CONTROLLERS[key][0], "key": key, "runs": len(rs),
               "failed": sum(r["failed"] is not None for r in rs)}
        for a in AXES:
            row[f"rms_e{a}"] = mean_sd([r["metrics"][f"rms_e{a}"] for r in ok])
            pk = PAPER_KEY.get(key)
            row[f"paper_rms_e{a}"] = PAPER_TABLE2[pk][f"rms_e{a}"] if pk else None
        for a in AXES:
            row[f"rms_e{a}_steady"] = mean_sd([r["metrics"][f"rms_e{a}_steady"] for r in ok])
        for m in ("effort_M", "effort_T", "chattering_M"):
            row[m] = mean_sd([r["metrics"][m] for r in ok])
        row["sat_steps_after_1s"] = mean_sd([r["metrics"]["saturated_steps_after_1s"]
                                             for r in ok])
        if ok and "fhat_max_abs" in ok[0]:
            row["fhat_max_abs"] = mean_sd([r["fhat_max_abs"] for r in ok])
            row["fhat_z_tail_mean"] = mean_sd([r["fhat_z_tail_mean"] for r in ok])
        rows.append(row)
    return rows


TABLE2_COLUMNS = ("controller", "runs", "rms_ex", "paper_rms_ex", "rms_ey", "paper_rms_ey",
                  "rms_ez", "paper_rms_ez", "rms_ex_steady", "rms_ey_steady", "rms_ez_steady",
                  "effort_M", "effort_T", "chattering_M",
                  "sat_steps_after_1s", "fhat_max_abs", "fhat_z_tail_mean", "failed")
TABLE2_HEADERS = {
    "rms_ex": "RMS e_x [m]", "paper_rms_ex": "paper e_x", "rms_ey": "RMS e_y [m]",
    "paper_rms_ey": "paper e_y", "rms_ez": "RMS e_z [m]", "paper_rms_ez": "paper e_z",
    **{f"rms_e{a}_steady": f"e_{a}, t ≥ {STEADY_AFTER:g} s" for a in AXES},
    "effort_M": "∫‖M‖dt [N m s]", "effort_T": "∫|T−mg|dt [N s]",
    "chattering_M": "TV(M)/s [N m/s]", "sat_steps_after_1s": "saturated steps >1 s",
    "fhat_max_abs": "max |F̂| >1 s [m/s²]", "fhat_z_tail_mean": "mean F̂_z, last 20 s [m/s²]",
}


def baseline_gains_flown(options: CompareOptions) -> dict:
    """The baselines' default gains as the flown FMUs declare them, and the committed file.

    Returns
    -------
    dict
        ``flown`` (law -> {gain: start value} read from each FMU's modelDescription),
        ``committed`` (law -> gains of ``baseline_gains.json``), ``tuning`` (its summary)
        and ``stale`` (laws whose FMU defaults differ from the file: rebuild the FMUs).
    """
    from fmpy import read_model_description

    from orchestrator.cosim.system.toml_reader import read_toml as load_assembly
    from orchestrator.fmubuild.catalogue import BASELINES, POSITION_FMUS
    from orchestrator.study.tune_baselines.options import GAINS_FILE, PLACEHOLDERS

    folder = Path(load_assembly(options.assembly, fmu_dir=options.fmu_dir, check=False).fmu_dir)
    doc = json.loads(Path(GAINS_FILE).read_text(encoding="utf-8"))
    flown = {}
    for law in BASELINES:
        md = read_model_description(str(folder / POSITION_FMUS[law]), validate=False)
        starts = {v.name: float(v.start) for v in md.modelVariables
                  if v.causality == "parameter" and v.name in PLACEHOLDERS[law]}
        flown[law] = starts
    committed = doc.get("gains", {})
    stale = [law for law in flown if any(
        abs(flown[law][k] - float(committed.get(law, {}).get(k, math.nan))) > 1e-9 * max(
            1.0, abs(flown[law][k])) or math.isnan(float(committed.get(law, {}).get(k, math.nan)))
        for k in flown[law])]
    return {"flown": flown, "committed": committed, "tuning": doc.get("tuning", {}),
            "stale": stale}


def attitude_rows(results: Sequence[Mapping], group: str) -> list[dict]:
    """Per attitude controller and angle, the figures of merit of the ``group`` flights
    (``attitude``: the MFISMC row is the table's ASMC ``paper`` flight of seed 0)."""
    rows = []
    for att in ("mfismc", "pid"):
        r = next((r for r in results if r["group"] == group and r["attitude"] == att), None)
        if r is None and group == "attitude" and att == "mfismc":
            r = next((r for r in results if r["group"] == "table" and r["key"] == "asmc-paper"
                      and r["seed"] == 0), None)
        if r is None or "att_metrics" not in r:
            continue
        for a in ANGLES:
            s = r["att_metrics"][a]
            rows.append({"attitude controller": "MFISMC" if att == "mfismc" else "PID",
                         "angle": a, **s, "failed": r["failed"]})
    return rows


ATT_COLUMNS = ("attitude controller", "angle", "e0_deg", "band_deg", "settling_s",
               "steady_state_deg", "max_abs_last_deg", "overshoot_deg", "overshoot_pct",
               "max_abs_after_2s_deg", "failed")
ATT_HEADERS = {"e0_deg": "e(0) [°]", "band_deg": "band [°]", "settling_s": "settling [s]",
               "steady_state_deg": "steady-state |e| [°]",
               "max_abs_last_deg": "steady-state max |e| [°]", "overshoot_deg": "overshoot [°]",
               "overshoot_pct": "overshoot [% of e(0)]",
               "max_abs_after_2s_deg": "max |e| after 2 s [°]"}
NOISE_COLUMNS = ("attitude controller", "angle", "max_abs_deg", "max_abs_after_2s_deg",
                 "overshoot_deg", "overshoot_pct", "steady_state_deg", "failed")
NOISE_HEADERS = {**ATT_HEADERS, "max_abs_deg": "max |e| [°]"}
