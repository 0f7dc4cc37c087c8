"""Every verb leaves its temporary folder as it found it (docs/cosim.md, Interruptions).

Each verb runs in a subprocess with a TMPDIR of its own; afterwards that folder is empty:
no extracted FMU, no work folder (``regress`` used to leave one per run), no Dask scratch
space (the executor gives its cluster a folder of its own and removes it).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(not (REPO / "fmus" / "QuadrotorPlant.fmu").exists(),
                                reason="fmus/ not built")

VERBS = {
    "info": ["info", "QuadrotorPlant"],
    "simulate": ["simulate", "--t-end", "0.5", "--out", "{out}"],
    "export-ssp": ["export-ssp", "--out", "{out}/paper.ssp"],
    "build": ["build", "--only", "Trajectory", "--out", "{out}"],
    "identify": ["identify", "--t1", "1", "--out", "{out}"],
    "regress": ["regress"],
    "compare-dask": ["compare", "--t-end", "1", "--workers", "2", "--out", "{out}"],
    "sweep-dask": ["sweep", str(REPO / "studies" / "robust_table2.toml"), "--runs", "1",
                   "--t-end", "1", "--workers", "2", "--out", "{out}"],
}
SLOW = {"regress", "compare-dask", "sweep-dask"}


@pytest.mark.parametrize("verb", [pytest.param(v, marks=pytest.mark.slow) if v in SLOW
                                  else v for v in VERBS])
def test_verb_leaves_the_temporary_folder_empty(tmp_path, verb):
    tmp, out = tmp_path / "tmp", tmp_path / "out"
    tmp.mkdir()
    argv = [a.format(out=out) for a in VERBS[verb]]
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", *argv], cwd=REPO,
                          env=dict(os.environ, TMPDIR=str(tmp)), capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert sorted(p.name for p in tmp.iterdir()) == []
