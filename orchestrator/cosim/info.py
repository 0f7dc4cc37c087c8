"""Human-readable description of an FMU: ports, types, units, parameters, defaults,
direct feedthrough and the variables that take start values."""

from __future__ import annotations

from pathlib import Path

from orchestrator.cosim.description.model import fmu_info


def _feeds(info, name: str) -> str:
    declared = info.dependencies.get(name)
    inputs = info.feedthrough(name)
    if not inputs:
        return "no feedthrough"
    suffix = " (no dependencies declared: every input)" if declared is None else ""
    return f"feeds through from {' '.join(inputs)}{suffix}"


def _binaries(info) -> str:
    from orchestrator.cosim.description.model import FMUFormatError, check_runnable

    listed = ", ".join(sorted(p for p, files in info.binaries.items() if files)) or "none"
    try:
        check_runnable(info)
    except FMUFormatError:
        return f"{listed} (none for this platform: it cannot run here)"
    return listed


def describe(path: Path) -> str:
    """The text ``quadfmu info`` prints for one FMU.

    Raises
    ------
    FMUFormatError
        For a file that is not a readable FMI 2.0 co-simulation FMU (naming it).
    """
    from fmpy import read_model_description

    info = fmu_info(path)  # refuses a broken FMU with its path and the reason
    md = read_model_description(str(path), validate=False)
    lines = [
        f"{md.modelName}  ({Path(path).name}, FMI {md.fmiVersion}, {md.generationTool})",
        f"  {md.description or ''}".rstrip(),
        f"  guid {md.guid}",
        f"  binaries: {_binaries(info)}",
    ]
    if md.defaultExperiment is not None:
        de = md.defaultExperiment
        lines.append(f"  default experiment: start {de.startTime}, stop {de.stopTime}, "
                     f"step {de.stepSize}")
    groups = {"input": [], "output": [], "parameter": [], "state": []}
    for v in md.modelVariables:
        if v.causality in groups:
            groups[v.causality].append(v)
        elif v.initial in ("exact", "approx") and v.variability != "constant":
            groups["state"].append(v)
    titles = (("Inputs", "input"), ("Outputs", "output"), ("Parameters", "parameter"),
              ("Other start values (initial exact/approx)", "state"))
    for title, key in titles:
        vs = groups[key]
        lines.append(f"\n{title} ({len(vs)}):")
        w = max((len(v.name) for v in vs), default=4)
        for v in vs:
            unit = v.unit or ("-" if v.type != "Real" else "")
            start = "" if v.start is None else str(v.start)
            desc = v.description or ""
            extra = f"  [{_feeds(info, v.name)}]" if key == "output" else ""
            lines.append(f"  {v.name:<{w}}  {v.type:<11} {unit:<8} {start:>12}  {desc}{extra}")
    return "\n".join(lines)
