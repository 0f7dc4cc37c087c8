"""quadfmu's host side: the co-simulation core, the build of our FMUs, the paper's studies.

- :mod:`orchestrator.cosim`: a generic FMI 2.0 co-simulation core (FMU instances,
  assemblies from TOML or SSP, the fixed-step master, the record); it knows nothing of
  quadrotors.
- :mod:`orchestrator.fmubuild`: builds our FMUs from ``src/`` and runs their laws in-process.
- :mod:`orchestrator.study`: the paper's studies (metrics, reports, identify, compare,
  tune-baselines, SARSA, regress, sweep, reproduce).
- :mod:`orchestrator.cli`: ``quadfmu VERB``.

``from orchestrator import master`` keeps working: it is :mod:`orchestrator.cosim.master`.
"""

import importlib

#: short names kept for the Python API (``from orchestrator import master``)
_ALIASES = {"master": "orchestrator.cosim.master", "record": "orchestrator.cosim.record"}


def __getattr__(name):
    if name in _ALIASES:
        return importlib.import_module(_ALIASES[name])
    raise AttributeError(f"module 'orchestrator' has no attribute {name!r}")
