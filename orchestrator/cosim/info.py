"""Human-readable description of an FMU: ports, units, parameters, defaults."""

from __future__ import annotations

from pathlib import Path


def describe(path: Path) -> str:
    from fmpy import read_model_description

    md = read_model_description(str(path), validate=False)
    lines = [
        f"{md.modelName}  ({Path(path).name}, FMI {md.fmiVersion}, {md.generationTool})",
        f"  {md.description or ''}".rstrip(),
        f"  guid {md.guid}",
    ]
    if md.defaultExperiment is not None:
        de = md.defaultExperiment
        lines.append(f"  default experiment: start {de.startTime}, stop {de.stopTime}, "
                     f"step {de.stepSize}")
    groups = {"input": [], "output": [], "parameter": []}
    for v in md.modelVariables:
        if v.causality in groups:
            groups[v.causality].append(v)
    for title, key in (("Inputs", "input"), ("Outputs", "output"), ("Parameters", "parameter")):
        vs = groups[key]
        lines.append(f"\n{title} ({len(vs)}):")
        w = max((len(v.name) for v in vs), default=4)
        for v in vs:
            unit = v.unit or ("-" if v.type != "Real" else "")
            start = "" if v.start is None else str(v.start)
            desc = v.description or ""
            lines.append(f"  {v.name:<{w}}  {v.type:<7} {unit:<8} {start:>12}  {desc}")
    return "\n".join(lines)
