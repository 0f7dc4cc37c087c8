"""Bad input to ``quadfmu`` is refused before the first step: exit 2, no traceback, a
message that names the file or flag, the variable, the value and the rule."""

from __future__ import annotations

import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator import cli
from orchestrator.cosim import instance as fmu_module

REPO = Path(__file__).resolve().parents[2]
FMUS = REPO / "fmus"
PAPER = REPO / "assemblies" / "paper.toml"
pytestmark = pytest.mark.skipif(not (FMUS / "QuadrotorPlant.fmu").exists(),
                                reason="fmus/ not built")


@pytest.fixture
def no_run(monkeypatch):
    """Any instantiation fails the test: every refusal comes before the run."""
    monkeypatch.setattr(fmu_module.FMUInstance, "instantiate",
                        lambda self: pytest.fail("an FMU was instantiated"))


def refused(capsys, argv, *patterns) -> str:
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    for pattern in patterns:
        assert re.search(pattern, err), (pattern, err)
    return err


def simulate(tmp_path, *extra):
    return ["simulate", "--t-end", "0.01", "--fmu-dir", str(FMUS), "--out",
            str(tmp_path / "out"), *extra]


@pytest.mark.parametrize("value, pattern", [
    ("1_6", r"--set plant\.m='1_6'.*Real.*decimal"),
    ("abc", r"--set plant\.m='abc'.*Real.*decimal"),
    ("0x10", r"--set plant\.m='0x10'.*Real"),
    ("nan", r"--set plant\.m='nan'"),
    ("-1e400", r"--set plant\.m=.*finite"),
])
def test_set_values_are_read_strictly(tmp_path, capsys, no_run, value, pattern):
    refused(capsys, simulate(tmp_path, "--set", f"plant.m={value}"), pattern)


def _toml(tmp_path, extra: str, base: Path = PAPER) -> Path:
    text = base.read_text().replace('fmu_dir = "../fmus"', f'fmu_dir = "{FMUS}"')
    path = tmp_path / "a.toml"
    path.write_text(text + "\n" + extra)
    return path


@pytest.mark.parametrize("extra, pattern", [
    ("[components.position.parameters]\nxbar_scale = [0.5, 0.5]\n",
     r"'xbar_scale' is 12 \(12 elements\).*gives 2 element.*every element"),
    ("[components.attitude.parameters]\nG = [[1.0, 0.0], [0.0, 1.0]]\n",
     r"'G' is 3x3 \(9 elements\).*gives 4"),
    ("[components.attitude.parameters]\nG = [[1.0, 0.0, 0.0], [0.0, 1.0], [0.0, 0.0, 1.0]]\n",
     r"'G' is 3x3.*gives 8"),
    ("[components.plant.parameters]\nm = [1.6, 1.7]\n", r"'m' is a scalar Real, got a list"),
])
def test_array_values_must_have_their_shape(tmp_path, capsys, no_run, extra, pattern):
    asm = _toml(tmp_path, extra)  # the paper file has no parameter tables: append ours
    refused(capsys, simulate(tmp_path, "--assembly", str(asm)), pattern)


def test_connection_with_no_signals_is_refused(tmp_path, capsys, no_run):
    asm = _toml(tmp_path, '[[connections]]\nfrom = "plant"\nto = "position"\nsignals = []\n')
    refused(capsys, simulate(tmp_path, "--assembly", str(asm)), r"'signals' is empty")


def test_self_loop_is_refused(tmp_path, capsys, no_run):
    text = PAPER.read_text().replace('fmu_dir = "../fmus"', f'fmu_dir = "{FMUS}"')
    text = text.replace('signals = ["T"]', 'signals = ["T"]\n\n[[connections]]\nfrom = "plant"'
                        '\nto = "plant"\nsignals = ["z->Mx"]', 1)
    asm = tmp_path / "loop.toml"
    asm.write_text(text)
    refused(capsys, simulate(tmp_path, "--assembly", str(asm)),
            r"plant -> plant.*its own component")


def test_out_that_is_a_file_or_under_one(tmp_path, capsys, no_run):
    afile = tmp_path / "file"
    afile.write_text("x")
    refused(capsys, ["simulate", "--t-end", "0.01", "--out", str(afile)],
            r"--out .*file: is a file, not a folder")
    refused(capsys, ["simulate", "--t-end", "0.01", "--out", str(afile / "sub")],
            r"--out .*lies under .*file, which is a file")


def test_unwritable_out_is_found_before_the_run(tmp_path, capsys, no_run, monkeypatch):
    import tempfile

    def denied(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "TemporaryFile", denied)  # also works as root
    refused(capsys, ["simulate", "--t-end", "0.01", "--out", str(tmp_path / "ro")],
            r"--out .*cannot write there \(Permission denied\)")


def test_record_larger_than_the_disk_is_refused_with_the_estimate(tmp_path, capsys, no_run):
    refused(capsys, ["simulate", "--t-end", "1e9", "--out", str(tmp_path / "big")],
            r"would write about [0-9.e+]+ GiB of result\.csv, more than the .* free")


@pytest.fixture(scope="module")
def paper_ssp(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("ssp") / "paper.ssp"
    assert cli.main(["export-ssp", "--t-end", "1", "--out", str(path)]) == 0
    return path


def _edit_ssd(src: Path, dst: Path, old: str, new: str) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                text = data.decode()
                assert old in text
                data = text.replace(old, new, 1).encode()
            zout.writestr(item, data)
    return dst


def test_exported_ssp_is_world_readable(paper_ssp):
    assert paper_ssp.stat().st_mode & 0o044 == 0o044


@pytest.mark.parametrize("old, new, pattern", [
    ('step="0.001"', 'step="0"', r"\.ssp: annotation .* step = '0': a step must be positive"),
    ('every="1"', 'every="0"', r"\.ssp: .*every = '0': 'every' must be an integer >= 1"),
    ('stopTime="1.0"', 'stopTime="nan"',
     r"\.ssp: ssd:DefaultExperiment stopTime = 'nan': must be finite"),
    ('startTime="0.0"', 'startTime="abc"',
     r"\.ssp: ssd:DefaultExperiment startTime = 'abc': must be a number"),
])
def test_ssp_timing_is_checked_like_toml(paper_ssp, tmp_path, capsys, no_run, old, new,
                                         pattern):
    bad = _edit_ssd(paper_ssp, tmp_path / "bad.ssp", old, new)
    refused(capsys, ["simulate", "--assembly", str(bad), "--out", str(tmp_path / "o")],
            pattern)


@pytest.mark.parametrize("content", [b"junk", None, b"<fmiModelDescription"])
def test_info_on_a_broken_fmu(tmp_path, capsys, content):
    path = tmp_path / "Broken.fmu"
    if content == b"junk":
        path.write_bytes(content)
    else:
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("modelDescription.xml" if content else "other.txt", content or b"x")
    refused(capsys, ["info", str(path)], r"Broken\.fmu: (not a readable FMU|cannot read)")


def test_duplicate_value_reference_is_refused(tmp_path, capsys):
    src, path = FMUS / "QuadrotorPlant.fmu", tmp_path / "Dup.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(path, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                refs = re.findall(r'name="([xy])" valueReference="(\d+)"', text)
                (_, vx), (_, vy) = refs[0], refs[1]
                text = text.replace(f'name="y" valueReference="{vy}"',
                                    f'name="y" valueReference="{vx}"', 1)
                data = text.encode()
            zout.writestr(item, data)
    refused(capsys, ["info", str(path)], r"value reference \d+ to 'x' \(output\), 'y'")


def _limited(limit: int):
    def apply():
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


@pytest.mark.skipif(not (REPO / "fmus" / "QuadrotorPlant.fmu").exists(), reason="fmus/ not built")
def test_a_write_that_fails_mid_run_keeps_whole_rows(tmp_path):
    """result.csv meets a 1 MB file size limit (as a full disk would stop it): the CLI
    says the record's sink failed and why, without a traceback, exit 1; result.csv is cut
    back to whole rows (it used to end inside a row) and metrics.json counts them."""
    import json

    from orchestrator.cosim.record import read_csv

    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "simulate", "--t-end",
                           "3", "--out", str(out)], cwd=REPO, capture_output=True, text=True,
                          preexec_fn=_limited(1_000_000), timeout=300)
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    assert "the record's sink failed" in proc.stderr and "File too large" in proc.stderr
    size = (out / "result.csv").stat().st_size
    assert 500_000 < size <= 1_000_000
    assert (out / "result.csv").read_bytes().endswith(b"\n")
    rec = read_csv(out / "result.csv")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["n_rows_written"] == len(rec) > 400
    np.testing.assert_allclose(np.diff(rec["time"]), 1e-3, rtol=1e-9)


@pytest.mark.skipif(not (REPO / "fmus" / "QuadrotorPlant.fmu").exists(), reason="fmus/ not built")
def test_a_report_that_cannot_be_written_is_a_message(tmp_path, monkeypatch, capsys):
    """A full disk while the report is written (provoked here by making our own report
    writer raise ENOSPC): the CLI names the file and the reason, exit 1, no traceback;
    result.csv, streamed before, stays whole."""
    from orchestrator.study import report

    out = tmp_path / "out"

    def full(rec, folder, info, plan=None):
        raise OSError(28, "No space left on device", str(folder / "signals.png"))

    monkeypatch.setattr(report, "simulate_report", full)
    code = cli.main(["simulate", "--t-end", "0.05", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1
    assert f"quadfmu: simulate: No space left on device: {out / 'signals.png'}" in err
    assert len((out / "result.csv").read_text().splitlines()) == 52


@pytest.mark.parametrize("argv, pattern", [
    (["compare", "--workers", "-1"], r"workers = -1: must be an integer >= 1"),
    (["compare", "--scheduler", "nonsense"], r"scheduler = 'nonsense': must be an address"),
    (["tune-baselines", "--workers", "0"], r"workers = 0: must be an integer >= 1"),
    (["identify", "--workers", "0"], r"workers = 0: must be an integer >= 1"),
    (["tune", "--workers", "-2"], r"workers = -2: must be an integer >= 1"),
    (["regress", "--workers", "0"], r"--workers 0: must be an integer >= 1"),
])
def test_executor_flags_are_checked_before_any_work(tmp_path, capsys, no_run, argv, pattern):
    out = [] if argv[0] == "regress" else ["--out", str(tmp_path / "out")]
    refused(capsys, [*argv, *out], pattern)


@pytest.mark.slow
def test_a_listener_that_is_not_a_scheduler_is_named(tmp_path):
    """Something accepts connections at the address but never speaks Dask (the quick
    check before any work, a TCP connection, passes): after Dask's connect timeout (set
    to 3 s here through Dask's own configuration; 30 s by default) and 10 s for Dask's
    handshake, the verb says it cannot connect to the scheduler (distributed alone waited
    for the handshake for ever), exit 1."""
    import os
    import socket

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    port = server.getsockname()[1]
    env = dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="3s")
    try:
        proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "compare", "--t-end",
                               "1", "--scheduler", f"tcp://127.0.0.1:{port}", "--out",
                               str(tmp_path / "o")],
                              cwd=REPO, capture_output=True, text=True, timeout=300, env=env)
    finally:
        server.close()
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert f"quadfmu: compare: cannot connect to the Dask scheduler at tcp://127.0.0.1:{port}" \
        in proc.stderr
    assert "no Dask scheduler answered within 13 s" in proc.stderr
