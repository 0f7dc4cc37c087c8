"""The README's Python API, as a user's script runs it (in its own process: a pythonfmu FMU
loaded into a process makes that process's ``pythonfmu`` the FMU's bundled copy, which
the builds of other test FMUs in the pytest process must not pick up)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    from orchestrator import master
    from orchestrator.cosim import master as core_master
    import orchestrator
    rec = master.run(sys.argv[1], params={"plant.m": 1.6}, t_end=0.02)
    try:
        orchestrator.no_such_thing
        missing = None
    except AttributeError as e:
        missing = str(e)
    print(json.dumps({
        "same": master is core_master,
        "names": list(rec.dtype.names[:2]),
        "has_z": "plant.z" in rec.dtype.names,
        "time": rec["time"].tolist(),
        "finite": bool(np.all(np.isfinite(rec["plant.z"]))),
        "missing": missing,
    }))
""")


def test_readme_python_api(tmp_path):
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(REPO / "assemblies" / "paper.toml")],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["same"], "from orchestrator import master is not orchestrator.cosim.master"
    assert out["names"][0] == "time" and out["has_z"] and out["finite"]
    assert out["time"] == [k * 1e-3 for k in range(21)]  # t_k = t0 + k*h, from the integer k
    assert out["missing"] and "no_such_thing" in out["missing"]


def test_the_readme_shows_the_api_tested_here():
    """The script above is the README's "Python API" block, shortened to 20 ms: the block
    must keep the import and the call it runs (an edit of one without the other fails)."""
    import re

    text = (REPO / "README.md").read_text(encoding="utf-8")
    m = re.search(r"^## Python API\n\n```python\n(.*?)^```", text, re.M | re.S)
    assert m, "README.md has no '## Python API' section opening with a python block"
    block = m.group(1)
    assert "from orchestrator import master" in block
    call = 'master.run("assemblies/paper.toml", params={"plant.m": 1.6}, t_end='
    assert call in block and call in SCRIPT.replace("sys.argv[1]", '"assemblies/paper.toml"')
    assert 'rec["time"], rec["plant.z"]' in block
