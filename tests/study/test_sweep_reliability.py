"""Studies never report a lost run as done, and never mix or drop rows silently
(issue 21): the FMU cache verified, bounded and cleaned; ``--resume`` refusing a
changed study or a journal it cannot read; bad ``--scheduler`` addresses refused before
anything is written; lost runs (a scheduler that dies) exit 3 with every finished row
kept; ``--replay`` never writes into the study's folder; overflowing samples refused.

Real FMUs, real ``quadfmu sweep`` runs (in this process with ``--workers 1``, or in a
subprocess), real Dask schedulers and workers on 127.0.0.1."""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from orchestrator.cli import main
from orchestrator.study.sweep import fmucache
from tests.study.conftest import TINY, assert_same_rows, rows, sweep

REPO = Path(__file__).resolve().parents[2]
FMUS = REPO / "fmus"
DASK = str(Path(sys.executable).with_name("dask")) if Path(sys.executable).with_name(
    "dask").exists() else (shutil.which("dask") or "dask")


@pytest.fixture(scope="module")
def module_cache(tmp_path_factory):
    """One FMU cache for the module's studies (QUADFMU_FMU_CACHE set meanwhile)."""
    cache = tmp_path_factory.mktemp("fmu-cache")
    before = os.environ.get("QUADFMU_FMU_CACHE")
    os.environ["QUADFMU_FMU_CACHE"] = str(cache)
    yield cache
    if before is None:
        os.environ.pop("QUADFMU_FMU_CACHE", None)
    else:
        os.environ["QUADFMU_FMU_CACHE"] = before


@pytest.fixture(scope="module")
def flown(tmp_path_factory, module_cache):
    """The tiny study (3 draws x 2 variants x 1 s) flown once in this process."""
    base = tmp_path_factory.mktemp("flown")
    study = base / "tiny.toml"
    study.write_text(TINY)
    out = base / "study"
    assert main(["sweep", str(study), "--out", str(out), "--workers", "1"]) == 0
    return out


@pytest.fixture
def study_dir(flown, tmp_path) -> Path:
    """A copy of the flown study to change."""
    return Path(shutil.copytree(flown, tmp_path / "study"))


def _refused(capsys, argv, *needles) -> str:
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


# -- finding 3: the FMU cache ---------------------------------------------------------

def _flip_a_byte(path: Path) -> None:
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    path.write_bytes(bytes(raw))


def test_a_cached_fmu_with_a_flipped_byte_is_replaced_not_flown(tmp_path, monkeypatch,
                                                                  capsys):
    """A cache holding every FMU of the study with one byte flipped (same size): the
    study replaces each copy by the right bytes and every run flies (before: every run
    failed with 'Bad CRC-32' and the study exited 0)."""
    from orchestrator.study.sweep.parse import load_study
    from orchestrator.study.sweep.plan import make_plan

    cache = tmp_path / "cache"
    monkeypatch.setenv("QUADFMU_FMU_CACHE", str(cache))
    study = tmp_path / "tiny.toml"
    study.write_text(TINY)
    plan = make_plan(load_study(study))
    for digest, (name, raw) in plan.files.items():
        path = fmucache.cached_path(digest, name)
        path.parent.mkdir(parents=True)
        path.write_bytes(raw)
        _flip_a_byte(path)
        assert path.stat().st_size == len(raw)
    out = tmp_path / "out"
    code = main(["sweep", str(study), "--out", str(out), "--workers", "1", "--runs", "1"])
    capsys.readouterr()
    got = rows(out)
    assert [r["status"] for r in got] == ["ok", "ok"], [r["reason"] for r in got]
    assert code == 0
    for digest, (name, _) in plan.files.items():
        path = fmucache.cached_path(digest, name)
        assert hashlib.sha256(path.read_bytes()).hexdigest() == digest


def test_a_cache_altered_after_it_was_verified_is_not_flown(tmp_path, monkeypatch):
    """The worker checks the digest again when a run first uses a file: a copy altered
    between the set-up and the run raises FMUCacheError (the run is lost, not a result)."""
    from orchestrator.study.sweep import runone
    from orchestrator.study.sweep.parse import load_study
    from orchestrator.study.sweep.plan import make_plan

    monkeypatch.setenv("QUADFMU_FMU_CACHE", str(tmp_path / "cache"))
    study = tmp_path / "tiny.toml"
    study.write_text(TINY)
    plan = make_plan(load_study(study))
    fmucache.install(plan.files)
    spec = next(plan.specs())
    _comp, name, digest = spec.fmus[0]
    _flip_a_byte(fmucache.cached_path(digest, name))
    runone._assemblies.clear()
    with pytest.raises(fmucache.FMUCacheError, match=f"not the {digest} that keys it"):
        runone.run_one(spec)


def _entries(root: Path, n: int, size: int) -> list[str]:
    digests = []
    for i in range(n):
        raw = bytes([i]) * size
        digest = hashlib.sha256(raw).hexdigest()
        fmucache.install({digest: (f"F{i}.fmu", raw)}, root=root)
        os.utime(root / digest / fmucache.LOCK, (1000.0 + i, 1000.0 + i))  # i-th oldest
        digests.append(digest)
    return digests


def test_the_cache_is_bounded_and_spares_entries_in_use(tmp_path):
    """Four 100 kB entries under a 250 kB bound: the least recently used go first,
    except the one another process holds a shared lock on (in use), and the ones of
    the running study (keep); stale temporary files go too."""
    root = tmp_path / "cache"
    a, b, c, d = _entries(root, 4, 100_000)
    stale = root / c / ".F2.fmu.123.tmp"
    stale.write_bytes(b"torn")
    os.utime(stale, (time.time() - 2 * fmucache.STALE_TMP_S,) * 2)
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys, time; "
         "fd = os.open(sys.argv[1], os.O_RDWR); fcntl.flock(fd, fcntl.LOCK_SH); "
         "print('held', flush=True); time.sleep(120)", str(root / a / fmucache.LOCK)],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        removed = fmucache.prune(root, keep=[d], limit=250_000)
    finally:
        holder.kill()
        holder.wait(timeout=10)
    assert removed == [b, c]  # a is in use, d is kept; b and c were the oldest others
    assert sorted(p.name for p in root.iterdir()) == sorted([a, d])
    assert not stale.exists()
    # released: a can go now
    assert fmucache.prune(root, keep=[d], limit=150_000) == [a]


def test_the_cache_bound_is_checked_before_the_study(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("QUADFMU_FMU_CACHE_MAX_BYTES", "1GB")
    study = tmp_path / "tiny.toml"
    study.write_text(TINY)
    _refused(capsys, ["sweep", study, "--out", tmp_path / "o", "--workers", "1"],
             "QUADFMU_FMU_CACHE_MAX_BYTES = '1GB': must be an integer >= 0")
    assert not (tmp_path / "o" / "study.toml").exists()


# -- finding 9: --resume refuses a changed study, or a journal it cannot read ---------

def test_resume_refuses_a_study_toml_edited_by_hand(study_dir, capsys):
    stored = study_dir / "study.toml"
    stored.write_text(stored.read_text().replace("seed = 11", "seed = 12"))
    before = (study_dir / "runs.csv").read_bytes()
    _refused(capsys, ["sweep", "--out", study_dir, "--resume", "--workers", "1"],
             f"{stored}: the resolved study or its FMUs changed since the study began")
    assert (study_dir / "runs.csv").read_bytes() == before


def test_resume_refuses_a_study_whose_fmus_were_rebuilt(tmp_path, module_cache, capsys):
    fmus = Path(shutil.copytree(FMUS, tmp_path / "fmus"))
    study = tmp_path / "tiny.toml"
    study.write_text(TINY.replace('seed = 11', f'seed = 11\nfmu_dir = "{fmus}"'))
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--workers", "1", "--runs", "1"]) == 0
    traj = fmus / "Trajectory.fmu"
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(traj) as zin, zipfile.ZipFile(rebuilt, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        zout.writestr("documentation/rebuilt.txt", "a rebuild")
    rebuilt.replace(traj)
    capsys.readouterr()
    _refused(capsys, ["sweep", str(study), "--out", out, "--resume", "--workers", "1",
                      "--runs", "1"], "the resolved study or its FMUs changed")


def _header_renamed(path: Path) -> None:
    text = path.read_text()
    head, _, rest = text.partition("\n")
    path.write_text(head.replace("rms_ex", "rms_x", 1) + "\n" + rest)


@pytest.mark.parametrize("damage, needle", [
    (_header_renamed, "its header is not this study's columns (column "),
    (lambda p: p.write_bytes(p.read_bytes().replace(b",ok,", b",\xff\xfe,", 1)),
     "not UTF-8 (byte "),
    (lambda p: p.write_text(p.read_text().replace(",ok,,", ",ok," + "x" * 140_000 + ",", 1)),
     "field larger than field limit"),
    (lambda p: p.write_text(p.read_text().replace("\nd000001-asmc,", "\nd000001-asmc,,", 1)),
     "line 4 has"),
])
def test_resume_and_replay_refuse_a_journal_they_cannot_read(study_dir, capsys, damage,
                                                             needle):
    """No traceback, no row dropped silently: exit 2 naming runs.csv (before: a changed
    header resumed from scratch, discarding every row; the others were tracebacks)."""
    journal = study_dir / "runs.csv"
    damage(journal)
    before = journal.read_bytes()
    _refused(capsys, ["sweep", "--out", study_dir, "--resume", "--workers", "1"],
             f"--resume: {journal}", needle)
    assert journal.read_bytes() == before
    _refused(capsys, ["sweep", "--replay", study_dir, "--run", "d000001-pid", "--out",
                      study_dir.parent / "replay"], f"--replay: {journal}", needle)
    assert not (study_dir.parent / "replay" / "result.csv").exists()


def test_a_torn_last_row_is_the_only_run_flown_again(study_dir, flown, capsys):
    """A journal cut inside its last row (a kill while it was written): --resume keeps
    the five whole rows and flies the torn one alone; the rows equal the full study's."""
    journal = study_dir / "runs.csv"
    text = journal.read_text()
    assert text.endswith("\n")
    journal.write_text(text[:-25])
    assert main(["sweep", "--out", str(study_dir), "--resume", "--workers", "1"]) == 0
    err = capsys.readouterr().err
    assert "resuming: 5 runs done, 1 to fly" in err
    assert_same_rows(rows(study_dir), rows(flown))


# -- finding 13: samples that are not finite floats -----------------------------------

def test_a_lognormal_whose_exp_overflows_is_refused_naming_the_parameter(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace('dist = "uniform"\nmode = "factor"\nlow = 0.8\nhigh = 1.2',
                                'dist = "lognormal"\nmode = "factor"\nmean = 800.0\n'
                                'sigma = 0.1', 1))
    _refused(capsys, ["sweep", bad, "--out", tmp_path / "o", "--workers", "1"],
             "uncertain[0].mean = 800.0", "plant.m", "overflows a float: mean must be <= 709.78")
    assert not (tmp_path / "o" / "study.toml").exists()


def test_a_factor_that_overflows_on_every_draw_is_refused(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace("low = 0.8\nhigh = 1.2", "low = 1.2e308\nhigh = 1.7e308", 1))
    _refused(capsys, ["sweep", bad, "--out", tmp_path / "o", "--workers", "1"],
             "uncertain[0].param = 'plant.m': draw 0 gives it the value inf")


def test_a_later_draw_that_overflows_is_a_failed_run(tmp_path, module_cache, capsys):
    """A grid whose second point overflows plant.m: that draw's runs are failed rows
    naming the parameter; the others fly."""
    study = tmp_path / "grid.toml"
    study.write_text(TINY.replace("draws = 3\n", "").replace(
        'dist = "uniform"\nmode = "factor"\nlow = 0.8\nhigh = 1.2',
        'dist = "grid"\nmode = "factor"\nvalues = [1.0, 1.5e308]', 1).replace(
        'dist = "normal"\nmode = "offset"\nmean = 0.0\nstd = 0.1',
        'dist = "grid"\nmode = "offset"\nvalues = [0.0]', 1))
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--workers", "1"]) == 0
    got = {r["run_id"]: r for r in rows(out)}
    assert got["d000000-asmc"]["status"] == "ok"
    bad = got["d000001-pid"]
    assert bad["status"] == "failed" and "plant.m = inf is not finite" in bad["reason"]


# -- finding 14: --replay never writes into the study's folder ------------------------

def test_replay_refuses_the_studys_own_folder(study_dir, capsys):
    report = (study_dir / "report.md").read_bytes()
    _refused(capsys, ["sweep", "--replay", study_dir, "--run", "d000001-pid", "--out",
                      study_dir], "is the study's own folder")
    link = study_dir.parent / "link"
    link.symlink_to(study_dir)
    _refused(capsys, ["sweep", "--replay", study_dir, "--run", "d000001-pid", "--out", link],
             "is the study's own folder")
    assert (study_dir / "report.md").read_bytes() == report
    assert not (study_dir / "result.csv").exists()


# -- finding 11: --scheduler addresses, checked before anything is written ------------

GARBAGE = [
    ("tcp://", "must give a port"),
    ("tcp://h:notaport", "the port 'notaport' must be an integer from 1 to 65535"),
    ("tcp://[::1", "an IPv6 host in '[' must be closed by ']'"),
    ("inproc://x", "the scheme 'inproc' is not one of tcp://, tls://"),
    ("http://example.org:8786", "the scheme 'http' is not one of"),
    ("tcp://127.0.0.1:99999", "the port '99999' must be an integer from 1 to 65535"),
    ("tcp://:8786", "gives no host"),
    ("tcp://a b:8786", "must be HOST:PORT after the scheme, with no path, user or spaces"),
]


@pytest.mark.parametrize("address, rule", GARBAGE)
def test_a_malformed_scheduler_address_is_refused_before_anything_is_written(
        tmp_path, capsys, address, rule):
    study = tmp_path / "tiny.toml"
    study.write_text(TINY)
    out = tmp_path / "out"
    _refused(capsys, ["sweep", study, "--out", out, "--scheduler", address],
             f"--scheduler = {address!r}: {rule}")
    assert not (out / "study.toml").exists() and not (out / "runs.csv").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("verb", ["sweep", "compare", "identify", "tune", "tune-baselines"])
def test_an_unreachable_scheduler_is_refused_before_anything_is_written(tmp_path, capsys,
                                                                         verb):
    """Nothing listens at the port: exit 2 naming --scheduler at once (before: exit 1
    after Dask's 30 s connect timeout, with study.toml and an empty runs.csv left that
    refused the corrected command)."""
    import dask

    address = f"tcp://127.0.0.1:{_free_port()}"
    out = tmp_path / "out"
    argv = [verb, "--scheduler", address, "--out", out]
    if verb == "sweep":
        study = tmp_path / "tiny.toml"
        study.write_text(TINY)
        argv.insert(1, study)
    t0 = time.monotonic()
    with dask.config.set({"distributed.comm.timeouts.connect": "5s"}):
        _refused(capsys, argv, f"--scheduler = {address!r}: cannot connect (Connection "
                               "refused)")
    assert time.monotonic() - t0 < 5
    assert not out.exists() or sorted(p.name for p in out.iterdir() if
                                      not p.name.startswith(".")) == []


def test_the_corrected_command_runs_after_a_refused_scheduler(tmp_path, module_cache,
                                                              capsys):
    study = tmp_path / "tiny.toml"
    study.write_text(TINY)
    out = tmp_path / "out"
    _refused(capsys, ["sweep", study, "--out", out, "--scheduler", f"tcp://127.0.0.1:"
                      f"{_free_port()}"], "--scheduler")
    assert main(["sweep", str(study), "--out", str(out), "--workers", "1", "--runs", "1"]) == 0


def test_an_address_nothing_answers_at_is_refused_after_the_connect_timeout():
    """A non-routable address (TEST-NET-1, RFC 5737): refused after Dask's connect
    timeout, naming the option and the timeout."""
    import dask

    from orchestrator.study.executor import SchedulerAddressError, check_scheduler

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        with pytest.raises(SchedulerAddressError, match=r"--scheduler = 'tcp://192\.0\.2\.1:"
                           r"8786': (nothing answered within 1 s|cannot connect)"):
            check_scheduler("tcp://192.0.2.1:8786")


def test_good_addresses_parse():
    from orchestrator.study.executor import parse_address

    assert parse_address("tcp://127.0.0.1:8786") == ("tcp", "127.0.0.1", 8786)
    assert parse_address("tls://sched.example.org:1") == ("tls", "sched.example.org", 1)
    assert parse_address("tcp://[::1]:65535") == ("tcp", "::1", 65535)


# -- finding 15: planning a large study -----------------------------------------------

def test_planning_ten_million_draws_stays_within_a_memory_bound(tmp_path):
    """The documented maximum, 10,000,000 draws of two variants: planning, the check of
    draw 0, the first 2,000 runs laid out and the last run found by its id take less
    than 16 MB above the FMUs' own bytes (before: every run was laid out up front,
    several GB)."""
    import itertools
    import tracemalloc

    from orchestrator.study.sweep.parse import load_study
    from orchestrator.study.sweep.plan import make_plan

    study = tmp_path / "huge.toml"
    study.write_text(TINY.replace("draws = 3", "draws = 10000000"))
    tracemalloc.start()
    try:
        plan = make_plan(load_study(study))
        plan.check_first_draw()
        fmu_bytes = sum(len(raw) for _, raw in plan.files.values())
        first = list(itertools.islice(plan.specs(), 2000))
        last = plan.find("d9999999-pid")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert plan.n_runs == 20_000_000
    assert first[-1].run_id == "d000999-pid"
    assert last is not None and last.draw == 9_999_999
    assert plan.find("d10000000-pid") is None and plan.find("d000001-nope") is None
    assert peak - fmu_bytes < 16e6, peak


def test_planning_many_variants_shows_progress(tmp_path, capsys):
    """60 variants: the planning's progress is shown on stderr (the command then stops at
    the unreachable scheduler, before any run)."""
    variants = "".join(f'\n[[variants]]\nname = "v{i}"\nposition = "pid"\n' for i in range(60))
    head, _, rest = TINY.partition("[[variants]]")
    study = tmp_path / "many.toml"
    study.write_text(head + variants + "\n" + rest[rest.index("[[uncertain]]"):])
    err = _refused(capsys, ["sweep", study, "--out", tmp_path / "o", "--scheduler",
                            f"tcp://127.0.0.1:{_free_port()}"], "--scheduler")
    assert "planning" in err and "60/60" in err


@pytest.mark.slow
def test_the_executor_streams_its_items():
    """A real LocalCluster: at most ``window`` items are taken ahead of the results
    (before: the whole sequence was submitted at once)."""
    from orchestrator.study.executor import Executor

    taken = [0]

    def items():
        for i in range(300):
            taken[0] += 1
            yield i

    ahead = []
    with Executor(workers=2, dashboard=False) as ex:
        got = {}
        for done, (i, outcome) in enumerate(ex.as_completed(abs, items(), window=8), start=1):
            ahead.append(taken[0] - done)
            got[i] = outcome.value
    assert got == {i: i for i in range(300)}
    assert max(ahead) <= 8, max(ahead)


# -- finding 1: every listener we start is on loopback --------------------------------

def _listeners() -> set[tuple[str, int, int]]:
    import psutil

    me = psutil.Process()
    out = set()
    for p in [me, *me.children(recursive=True)]:
        try:
            conns = p.net_connections(kind="inet")
        except psutil.NoSuchProcess:
            continue
        out |= {(c.laddr.ip, c.laddr.port, p.pid) for c in conns
                if c.status == psutil.CONN_LISTEN}
    return out


@pytest.mark.slow
@pytest.mark.parametrize("host", [None, "127.0.0.2"])
def test_every_listener_of_a_local_cluster_is_on_its_host(host):
    """The LocalCluster's scheduler, dashboard, nannies and workers (every listening
    socket of this process and its children): all on 127.0.0.1, or on the address
    ExecutorOptions.host names (before: the dashboard listened on 0.0.0.0)."""
    from orchestrator.study.executor import Executor, ExecutorOptions

    before = _listeners()
    options = ExecutorOptions(workers=2) if host is None else ExecutorOptions(workers=2,
                                                                              host=host)
    with Executor(options=options) as ex:
        link = ex.dashboard_link
        mine = _listeners() - before
    assert link and link.startswith(f"http://{host or '127.0.0.1'}:")
    assert len(mine) >= 5, mine  # scheduler, dashboard, and a nanny and a worker each
    assert {ip for ip, _, _ in mine} == {host or "127.0.0.1"}, mine


def test_a_listening_host_must_be_an_ip_address():
    from orchestrator.study.executor import ExecutorOptions

    with pytest.raises(ValueError, match=r"host = 'everywhere': must be an IP address"):
        ExecutorOptions(host="everywhere")


# -- what held: a killed worker is retried by Dask ------------------------------------

def die_once(marker: str) -> int:
    """Kill this worker process the first time (no marker yet); return its pid after."""
    if not os.path.exists(marker):
        Path(marker).write_text("died")
        os._exit(1)
    return os.getpid()


@pytest.mark.slow
def test_a_killed_worker_is_retried_by_dask(tmp_path):
    from orchestrator.study.executor import Executor

    marker = tmp_path / "marker"
    with Executor(workers=2, dashboard=False) as ex:
        (pid,) = ex.map(die_once, [str(marker)])
    assert marker.read_text() == "died" and pid != os.getpid()


# -- finding 6: a study whose scheduler dies ------------------------------------------

@pytest.fixture
def killable_scheduler(tmp_path):
    """A real ``dask scheduler`` process and one one-thread worker; yields (address,
    scheduler process)."""
    file = tmp_path / "scheduler.json"
    procs = []

    def start(*args):
        procs.append(subprocess.Popen([DASK, *args], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, env=dict(os.environ)))
        return procs[-1]

    try:
        sched = start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                      "--scheduler-file", str(file))
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert file.exists(), "the scheduler did not start"
        start("worker", "--scheduler-file", str(file), "--nthreads", "1", "--no-dashboard",
              "--nworkers", "1")
        from distributed import Client

        with Client(scheduler_file=str(file), timeout="30s") as client:
            client.wait_for_workers(1, timeout=90)
            address = client.scheduler.address
        yield address, sched
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.kill()
            p.wait(timeout=20)


@pytest.mark.slow
def test_a_study_whose_scheduler_dies_exits_3_keeping_every_finished_row(
        tmp_path, killable_scheduler):
    """SIGKILL to the scheduler after two runs: the study exits 3 (before: 0, 'wrote ...
    (0 failed)' with the lost runs dropped as cancelled), keeps the rows that finished,
    says how many were lost and prints the --resume command, which then flies the rest."""
    address, sched = killable_scheduler
    cache = tmp_path / "cache"
    study = tmp_path / "study.toml"
    study.write_text(TINY.replace("draws = 3", "draws = 8"))
    out = tmp_path / "out"
    env = dict(os.environ, QUADFMU_FMU_CACHE=str(cache))
    cmd = [sys.executable, "-c", "import sys; from orchestrator.cli import main; "
           "sys.exit(main())", "sweep", str(study), "--out", str(out), "--scheduler", address]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    try:
        journal = out / "runs.csv"
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and journal.read_text().count("\n") >= 3:  # header + 2 rows
                break
            time.sleep(0.05)
        sched.send_signal(signal.SIGKILL)
        stdout, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 3, err[-3000:]
    kept = rows(out)
    assert 2 <= len(kept) < 16 and all(r["status"] == "ok" for r in kept)
    assert "runs were lost, not flown to the end" in err and "Traceback" not in err
    assert f"quadfmu sweep --out {out} --resume" in err
    assert "wrote" not in stdout
    assert "**Incomplete**" in (out / "report.md").read_text()
    again = sweep("--out", out, "--resume", "--workers", "2", timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    assert f"resuming: {len(kept)} runs done, {16 - len(kept)} to fly" in again.stderr
    full = rows(out)
    assert [r["run_id"] for r in full] == [f"d{d:06d}-{v}" for d in range(8)
                                           for v in ("asmc", "pid")]
    assert_same_rows([r for r in full if r["run_id"] in {k["run_id"] for k in kept}], kept)


def test_a_cache_that_cannot_be_written_ends_the_study_before_anything_is_written(
        tmp_path, monkeypatch):
    """The FMU cache's folder is a file: the study ends at its set-up with exit 1 naming
    the path (not a study of failed runs that exits 0), and nothing is written."""
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    study = tmp_path / "tiny.toml"
    study.write_text(TINY)
    out = tmp_path / "out"
    monkeypatch.setenv("QUADFMU_FMU_CACHE", str(blocker / "cache"))
    proc = sweep(study, "--out", out, "--workers", "1", "--runs", "1")
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and str(blocker) in proc.stderr
    assert not (out / "study.toml").exists() and not (out / "runs.csv").exists()
