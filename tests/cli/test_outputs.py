"""Issue 21 through the CLI: output files never written through a link, one writer per
output folder, column names quoted, a full disk named with the file and the real time,
archives refused before the run (a 300 MB modelDescription, wrong encodings, missing
binaries, zip-slip) with no result.csv left (docs/cosim.md, Output files; docs/cosim.md,
Archive limits).
"""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import pythonfmu.builder  # noqa: F401  (first: an FMU run in this process would shadow it)
from numpy.testing import assert_allclose

from orchestrator import cli
from orchestrator.cosim import files, record

REPO = Path(__file__).resolve().parents[2]
FMUS = REPO / "fmus"
PLANT = FMUS / "QuadrotorPlant.fmu"
PAPER = REPO / "assemblies" / "paper.toml"
pytestmark = pytest.mark.skipif(not PLANT.exists(), reason="fmus/ not built")
QUADFMU = [sys.executable, "-m", "orchestrator.cli"]


def quadfmu(*args, timeout=300, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*QUADFMU, *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout, **kw)


def no_traceback(proc) -> None:
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]


# -- no file written through a link ------------------------------------------------------

OUTPUTS = ("result.csv", "metrics.json", "report.md", "signals.png", "path3d.png")


@pytest.mark.slow
def test_simulate_replaces_planted_links_and_never_writes_through_them(tmp_path):
    """Every file simulate writes is a link to a file outside --out before the run: the
    files outside keep their bytes, each output is a plain file; --out itself is a link
    to a folder, which is allowed; result.csv reads back whole (it used to overwrite the
    file its link pointed to)."""
    real = tmp_path / "real-out"
    real.mkdir()
    out = tmp_path / "out"
    out.symlink_to(real, target_is_directory=True)
    victims = {}
    for name in OUTPUTS:
        victim = tmp_path / f"victim-{name}"
        victim.write_bytes(b"precious " + name.encode())
        (real / name).symlink_to(victim)
        victims[name] = victim
    code = cli.main(["simulate", "--t-end", "0.2", "--out", str(out)])
    assert code == 0
    for name, victim in victims.items():
        assert victim.read_bytes() == b"precious " + name.encode(), name
        assert not (real / name).is_symlink() and (real / name).is_file(), name
    rec = record.read_csv(out / "result.csv")
    assert len(rec) == 201
    assert_allclose(rec["time"][-1], 0.2, rtol=0, atol=1e-12)


def test_result_csv_streams_into_the_file_under_its_name(tmp_path):
    """The stream replaces a link at once and its rows are readable under the name while
    it is open (result.csv keeps streaming)."""
    victim = tmp_path / "victim"
    victim.write_text("precious")
    (tmp_path / "r.csv").symlink_to(victim)
    rec = np.zeros(100, dtype=[("time", "f8"), ("a.y", "f8")])
    rec["time"] = np.arange(100) * 0.01
    with record.CSVStream(tmp_path / "r.csv", rec.dtype.names) as stream:
        assert not (tmp_path / "r.csv").is_symlink()
        stream.write(rec[:64])
        assert len((tmp_path / "r.csv").read_text().splitlines()) == 65
        stream.write(rec[64:])
    assert victim.read_text() == "precious"
    hard = tmp_path / "hard-victim"
    hard.write_text("precious too")
    os.link(hard, tmp_path / "h.csv")
    with record.CSVStream(tmp_path / "h.csv", rec.dtype.names) as stream:
        stream.write(rec)
    assert hard.read_text() == "precious too"
    assert (tmp_path / "r.csv").stat().st_mode & 0o777 == 0o644
    assert_allclose(record.read_csv(tmp_path / "r.csv")["time"], rec["time"], rtol=0, atol=0)


def test_appending_never_follows_a_link(tmp_path):
    """The journal's appends (open_append) refuse a symbolic link and a file with other
    hard links, naming the file."""
    victim = tmp_path / "victim.csv"
    victim.write_text("a\n")
    (tmp_path / "runs.csv").symlink_to(victim)
    with pytest.raises(OSError, match="a symbolic link: quadfmu does not write through links"
                       ) as err:
        files.open_append(tmp_path / "runs.csv")
    assert err.value.filename == str(tmp_path / "runs.csv")
    os.link(victim, tmp_path / "hard.csv")
    with pytest.raises(OSError, match="a file with other hard links"):
        files.open_append(tmp_path / "hard.csv")
    assert victim.read_text() == "a\n"


@pytest.fixture
def tiny_study(tmp_path, monkeypatch) -> Path:
    from tests.study.conftest import TINY

    monkeypatch.setenv("QUADFMU_FMU_CACHE", str(tmp_path / "fmu-cache"))
    path = tmp_path / "tiny.toml"
    path.write_text(TINY.replace("draws = 3", "draws = 1"))
    return path


@pytest.mark.slow
def test_sweep_replaces_planted_links(tmp_path, tiny_study):
    """study.toml, runs.csv, runs.parquet, report.md and a figure of a sweep are links
    to files outside --out: those files are untouched, the outputs are plain files."""
    out = tmp_path / "study"
    out.mkdir()
    victims = {}
    for name in ("study.toml", "runs.parquet", "report.md", "box_rms_ex.png"):
        victim = tmp_path / f"victim-{name}"
        victim.write_text("precious")
        (out / name).symlink_to(victim)
        victims[name] = victim
    proc = quadfmu("sweep", tiny_study, "--out", out, "--workers", "1")
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name, victim in victims.items():
        assert victim.read_text() == "precious", name
        assert not (out / name).is_symlink(), name
    assert len(list(csv.DictReader((out / "runs.csv").open()))) == 2


# -- one writer per output folder --------------------------------------------------------

HOLDER = textwrap.dedent("""
    import sys, time
    from orchestrator.cosim.files import OutputLock
    OutputLock(sys.argv[1], "simulate").acquire()
    print("locked", flush=True)
    time.sleep(120)
""")


@pytest.mark.slow
def test_a_second_writer_into_one_out_is_refused_naming_the_process(tmp_path, tiny_study):
    """A simulate running into --out: a second simulate and a sweep into the same --out
    are refused at once (exit 2), naming the folder and the first one's pid; nothing of
    theirs is written. Once the holder is killed (SIGKILL: no clean-up of its own), the
    folder takes a new writer."""
    out = tmp_path / "out"
    first = subprocess.Popen([*QUADFMU, "simulate", "--t-end", "60", "--out", str(out)],
                             cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not (out / "result.csv").exists() or (out / "result.csv").stat().st_size < 1e5:
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.1)
        for argv in (["simulate", "--t-end", "0.1", "--out", out],
                     ["sweep", tiny_study, "--out", out, "--workers", "1"]):
            proc = quadfmu(*argv)
            assert proc.returncode == 2, proc.stderr
            no_traceback(proc)
            assert re.search(rf"--out {re.escape(str(out))}: the folder is in use by pid "
                             rf"{first.pid} on .*: quadfmu simulate, started", proc.stderr), \
                proc.stderr
        assert not (out / "study.toml").exists() and not (out / "runs.csv").exists()
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    proc = quadfmu("simulate", "--t-end", "0.1", "--out", out)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert len(record.read_csv(out / "result.csv")) == 101
    assert not (out / files.LOCK_NAME).exists()


def test_the_lock_goes_with_its_process_and_a_refused_lock_leaves_no_folder(tmp_path):
    """A holder killed with SIGKILL releases the lock (the kernel's flock); a refused
    writer into a folder it had to create leaves no folder behind."""
    out = tmp_path / "held"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], cwd=REPO,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(files.OutputBusy, match=rf"in use by pid {holder.pid} on "):
            files.OutputLock(out, "sweep").acquire()
    finally:
        holder.kill()
        holder.wait()
    with files.OutputLock(out, "sweep") as lock:
        assert f"pid {os.getpid()} " in lock.path.read_text()
    fresh = tmp_path / "fresh" / "deeper"
    lock = files.OutputLock(fresh, "sweep").acquire()
    lock.release()
    assert not fresh.exists()


# -- CSV quoting -----------------------------------------------------------------------


def _renamed_source(tmp_path: Path, names: dict[str, str]) -> Path:
    """The master's test source FMU with outputs renamed in its modelDescription."""
    sys.path.insert(0, str(REPO / "tests" / "cosim" / "fmu_src"))
    import qf_test_build

    built = qf_test_build.build_test_fmus()
    src = built["source"]
    dest = tmp_path / src.name
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                for old, new in names.items():
                    quoted = new.replace("&", "&amp;").replace('"', "&quot;")
                    text = text.replace(f'name="{old}"', f'name="{quoted}"', 1)
                data = text.encode()
            zout.writestr(info, data)
    return dest


NAMES = {"y": "x[1,2]", "n_steps": 'y"q'}


def test_column_names_csv_must_quote_are_quoted_and_read_back(tmp_path):
    """An FMU output named x[1,2] (FMI's 2-D array name) and one named y"q: the record is
    written by write_csv and by CSVStream with standard CSV quoting, and read back by
    Python's csv module, by pyarrow's CSV reader and by read_csv (it used to raise
    ValueError: field name ... cannot be written)."""
    from orchestrator.cosim.master import run
    from orchestrator.cosim.system.model import Assembly, Component, Experiment

    fmu = _renamed_source(tmp_path, NAMES)
    asm = Assembly(name="quoted", experiment=Experiment(step=0.1, t_end=0.5),
                   components=(Component("s", fmu.name),), fmu_dir=tmp_path)
    rec = run(asm)
    columns = ("time", "s.x[1,2]", 's.y"q')
    assert set(columns) <= set(rec.dtype.names)
    record.write_csv(rec, tmp_path / "w.csv")
    with record.CSVStream(tmp_path / "s.csv", rec.dtype.names) as stream:
        stream.write(rec)
    assert (tmp_path / "w.csv").read_bytes() == (tmp_path / "s.csv").read_bytes()
    header = (tmp_path / "w.csv").read_text().splitlines()[0]
    assert '"s.x[1,2]"' in header and '"s.y""q"' in header
    with (tmp_path / "w.csv").open(newline="") as handle:
        rows = list(csv.reader(handle))
    assert tuple(rows[0]) == rec.dtype.names and len(rows) == len(rec) + 1
    import pyarrow.csv as pacsv

    table = pacsv.read_csv(tmp_path / "w.csv")
    assert tuple(table.column_names) == rec.dtype.names
    assert_allclose(np.asarray(table["s.x[1,2]"]), rec["s.x[1,2]"], rtol=0, atol=0)
    back = record.read_csv(tmp_path / "s.csv")
    assert back.dtype.names == rec.dtype.names
    for name in columns:
        assert_allclose(back[name], rec[name], rtol=0, atol=0)
    try:
        import pandas
    except ImportError:
        pandas = None
    if pandas is not None:
        frame = pandas.read_csv(tmp_path / "w.csv")
        assert tuple(frame.columns) == rec.dtype.names


def test_simulate_writes_quoted_names_through_the_cli(tmp_path):
    fmu = _renamed_source(tmp_path, NAMES)
    (tmp_path / "q.toml").write_text(textwrap.dedent(f"""
        name = "quoted"
        fmu_dir = "{tmp_path.as_posix()}"
        [experiment]
        step = 0.1
        t_end = 0.5
        [components.s]
        fmu = "{fmu.name}"
    """))
    proc = quadfmu("simulate", "--assembly", tmp_path / "q.toml", "--out", tmp_path / "out")
    assert proc.returncode == 0, proc.stderr[-3000:]
    with (tmp_path / "out" / "result.csv").open(newline="") as handle:
        header = next(csv.reader(handle))
    assert "s.x[1,2]" in header and 's.y"q' in header


# -- a full disk -----------------------------------------------------------------------


def _file_size_limit(limit: int):
    def apply():
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    return apply


def test_a_full_disk_names_the_file_and_the_time_of_the_first_row_lost(tmp_path):
    """result.csv meets a 1.5 MB file size limit inside the run's single chunk: the
    message names result.csv and the time of the first row not written (it said "starts
    at t = 0.0 s", the chunk's first row, and named no file); the file holds whole rows,
    time strictly increasing (the retry of the failed chunk used to append rows from
    t = 0 again), and metrics.json counts them."""
    out = tmp_path / "out"
    proc = quadfmu("simulate", "--t-end", "3", "--out", out,
                   preexec_fn=_file_size_limit(1_500_000))
    assert proc.returncode == 1, proc.stderr[-3000:]
    no_traceback(proc)
    rec = record.read_csv(out / "result.csv")
    assert 500 < len(rec) < 3001
    assert np.all(np.diff(rec["time"]) > 0)
    lost = rec["time"][-1] + 1e-3
    match = re.search(r"the record's sink failed writing the rows from t = (\S+) s, and the "
                      r"run ended: File too large: (\S+)", proc.stderr)
    assert match, proc.stderr[-2000:]
    assert_allclose(float(match.group(1)), lost, rtol=0, atol=1e-9)
    assert match.group(2) == str(out / "result.csv")
    assert json.loads((out / "metrics.json").read_text())["n_rows_written"] == len(rec)


RETRY = textwrap.dedent("""
    import json, resource, signal, sys
    import numpy as np
    from orchestrator.cosim.record import CSVStream, StreamWriteError
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))
    rec = np.zeros(4000, dtype=[("time", "f8"), ("a.y", "f8")])
    rec["time"] = np.arange(4000) * 1e-3
    rec["a.y"][2000:] = np.pi  # later rows are longer than the first ones
    out = {}
    with CSVStream(sys.argv[1], rec.dtype.names) as stream:
        try:
            stream.write(rec)
        except StreamWriteError as exc:
            out["first"] = [exc.time, exc.rows, exc.filename]
        size = stream._handle.tell()
        try:
            stream.write(rec)  # what the master's clean-up does: hand the chunk again
        except StreamWriteError as exc:
            out["again"] = [exc.time, exc.rows]
        out["grew"] = stream._handle.tell() - size
    print(json.dumps(out))
""")


def test_a_stream_that_failed_refuses_later_writes(tmp_path):
    """After a failed write the stream raises again without writing: handing it the
    chunk again used to append its first rows after the last whole piece (time going
    back to 0 in result.csv, seen under a 1 MB limit)."""
    path = tmp_path / "r.csv"
    proc = subprocess.run([sys.executable, "-c", RETRY, str(path)], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    time_lost, rows, name = out["first"]
    assert name == str(path) and rows > 2000
    assert_allclose(time_lost, rows * 1e-3, rtol=0, atol=1e-12)
    assert out["again"] == out["first"][:2] and out["grew"] == 0
    rec = record.read_csv(path)
    assert len(rec) == rows and np.all(np.diff(rec["time"]) > 0)


# -- archives refused before the run --------------------------------------------------------


def _paper_with(tmp_path: Path, plant: Path) -> Path:
    """paper.toml's FMUs in tmp_path/fmus, the plant replaced by ``plant``."""
    folder = tmp_path / "fmus"
    folder.mkdir(parents=True, exist_ok=True)
    for fmu in FMUS.glob("*.fmu"):
        if fmu.name != "QuadrotorPlant.fmu":
            (folder / fmu.name).write_bytes(fmu.read_bytes())
    (folder / "QuadrotorPlant.fmu").write_bytes(plant.read_bytes())
    return folder


def _rebuilt(tmp_path: Path, name: str, edit=None, drop=lambda n: False, extra=()) -> Path:
    dest = tmp_path / name
    with zipfile.ZipFile(PLANT) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if drop(info.filename):
                continue
            data = zin.read(info.filename)
            if edit is not None and info.filename == "modelDescription.xml":
                data = edit(data)
            zout.writestr(info, data)
        for entry, data in extra:
            zout.writestr(entry, data)
    return dest


def _refused_before_the_run(tmp_path, plant: Path, *patterns) -> str:
    folder = _paper_with(tmp_path, plant)
    out = tmp_path / "out"
    proc = quadfmu("simulate", "--t-end", "0.1", "--fmu-dir", folder, "--out", out)
    assert proc.returncode == 2, proc.stderr[-3000:]
    no_traceback(proc)
    for pattern in patterns:
        assert re.search(pattern, proc.stderr), (pattern, proc.stderr)
    assert not (out / "result.csv").exists()
    assert "/quadfmu_" not in proc.stderr  # no temporary path
    return proc.stderr


@pytest.mark.parametrize("drop, has", [
    (lambda n: n.startswith("binaries/"), "none"),
    (lambda n: n.startswith("binaries/linux64/"), "win64"),
])
def test_an_fmu_without_a_binary_for_here_is_refused_before_the_run(tmp_path, drop, has):
    """It used to exit 1 after writing an empty result.csv, naming a temporary path."""
    plant = _rebuilt(tmp_path, "QuadrotorPlant.fmu", drop=drop)
    _refused_before_the_run(
        tmp_path / "run", plant,
        rf"component 'plant': {re.escape(str(tmp_path / 'run' / 'fmus'))}/QuadrotorPlant"
        rf"\.fmu: no binary for this platform \(linux64\).*binaries for: {has}")


def test_a_zip_slip_fmu_is_refused_at_the_checks_before_the_run(tmp_path):
    plant = _rebuilt(tmp_path, "QuadrotorPlant.fmu", extra=[("../../escape.txt", b"x")])
    _refused_before_the_run(tmp_path / "run", plant,
                            r"QuadrotorPlant\.fmu: unsafe entry '\.\./\.\./escape\.txt'")
    assert not (tmp_path / "escape.txt").exists()
    proc = quadfmu("info", plant)
    assert proc.returncode == 2 and "unsafe entry" in proc.stderr


@pytest.mark.parametrize("codec, declared", [("utf-16", None), ("utf-16-le", None),
                                             ("shift_jis", "Shift_JIS"), ("big5", "Big5"),
                                             ("euc_jp", "EUC-JP")])
def test_a_model_description_not_in_utf8_is_refused_by_info_and_simulate(tmp_path, codec,
                                                                          declared):
    def edit(data: bytes) -> bytes:
        text = re.sub(r"encoding=[\"'][^\"']*[\"']", f'encoding="{declared}"' if declared
                      else "", data.decode(), count=1)
        head, sep, body = text.partition("?>")
        return (head + sep + "\n<!-- \u65e5\u672c -->" + body).encode(codec)

    plant = _rebuilt(tmp_path, "QuadrotorPlant.fmu", edit=edit)
    proc = quadfmu("info", plant)
    assert proc.returncode == 2, proc.stderr
    no_traceback(proc)
    assert re.search(rf"{re.escape(str(plant))}: cannot read modelDescription\.xml: .*FMI 2\.0 "
                     r"requires UTF-8", proc.stderr), proc.stderr
    _refused_before_the_run(tmp_path / "run", plant,
                            r"QuadrotorPlant\.fmu: cannot read modelDescription\.xml: "
                            r".*FMI 2\.0 requires UTF-8")


@pytest.mark.parametrize("codec, declared", [("utf-16", None), ("shift_jis", "Shift_JIS"),
                                             ("big5", "Big5"), ("euc_jp", "EUC-JP")])
def test_an_ssd_not_in_utf8_is_refused_by_simulate(tmp_path, codec, declared):
    from orchestrator.cosim.system.load import load_assembly
    from orchestrator.cosim.system.ssp_format import SSD_NAME
    from orchestrator.cosim.system.ssp_writer import write_ssp

    good = write_ssp(load_assembly(PAPER, fmu_dir=FMUS), tmp_path / "good.ssp")
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(bad, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == SSD_NAME:
                text = data.decode().replace('encoding="UTF-8"', f'encoding="{declared}"'
                                             if declared else "", 1)
                head, sep, body = text.partition("?>")
                data = (head + sep + "\n<!-- \u65e5\u672c -->" + body).encode(codec)
            zout.writestr(info, data)
    proc = quadfmu("simulate", "--assembly", bad, "--t-end", "0.1", "--out", tmp_path / "out",
                   env=dict(os.environ, QUADFMU_CACHE=str(tmp_path / "cache")))
    assert proc.returncode == 2, proc.stderr
    no_traceback(proc)
    assert re.search(rf"{re.escape(str(bad))}: SystemStructure\.ssd: the document .*SSP 1\.0 "
                     r"requires UTF-8", proc.stderr), proc.stderr
    assert not (tmp_path / "out" / "result.csv").exists()
    assert not [p for p in (tmp_path / "cache" / "ssp").iterdir() if not p.name.startswith(".")]


def _peak_of(argv) -> tuple[subprocess.CompletedProcess, float, float]:
    """Run ``quadfmu ARGV`` and return it, its wall time (s) and its own VmHWM (MB)."""
    script = ("import sys\n"
              "def peak():\n"
              "    with open('/proc/self/status') as f:\n"
              "        kb = next(l.split()[1] for l in f if l.startswith('VmHWM:'))\n"
              "    print('VmHWM', kb, file=sys.stderr)\n"
              "from orchestrator.cli import main\n"
              "code = main(sys.argv[1:])\n"
              "peak(); sys.stderr.flush(); import os; os._exit(code)\n")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", script, *map(str, argv)], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    wall = time.perf_counter() - t0
    kb = int(proc.stderr.rsplit("VmHWM", 1)[1].split()[0])
    return proc, wall, kb / 1024


@pytest.mark.slow
def test_info_on_a_bomb_refuses_fast_and_small(tmp_path):
    """A 1.1 MB FMU whose modelDescription.xml unpacks to 300 MB: info refuses it from
    the archive's directory, naming the file, the size and the limit's variable, in well
    under a second of work and without the memory (it took 13 s and 656 MB)."""
    plant = tmp_path / "Bomb.fmu"
    with zipfile.ZipFile(PLANT) as zin, zipfile.ZipFile(plant, "w", zipfile.ZIP_DEFLATED,
                                                       compresslevel=9) as zout:
        for info in zin.infolist():
            if info.filename == "modelDescription.xml":
                text = zin.read(info.filename)
                head, tail = text.split(b"<ModelVariables>", 1)
                pad = b"<!-- " + b"x" * (1 << 20) + b" -->\n"
                entry = zipfile.ZipInfo(info.filename)
                entry.compress_type = zipfile.ZIP_DEFLATED
                with zout.open(entry, "w", force_zip64=True) as fh:
                    fh.write(head)
                    for _ in range(300):
                        fh.write(pad)
                    fh.write(b"<ModelVariables>" + tail)
            else:
                zout.writestr(info, zin.read(info.filename))
    assert plant.stat().st_size < 2 << 20
    baseline, base_wall, base_mb = _peak_of(["info", PLANT])
    assert baseline.returncode == 0, baseline.stderr[-2000:]
    proc, wall, mb = _peak_of(["info", plant])
    assert proc.returncode == 2, proc.stderr[-2000:]
    no_traceback(proc)
    assert re.search(r"Bomb\.fmu: modelDescription\.xml unpacks to 30\d\.\d MiB, more than "
                     r"the limit of 64\.0 MiB \(QUADFMU_MAX_XML_BYTES\)", proc.stderr), proc.stderr
    assert wall < base_wall + 2.0, (wall, base_wall)
    assert mb < base_mb + 30, (mb, base_mb)
