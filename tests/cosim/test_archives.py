"""Issue 21: FMU and SSP archives read within limits, safely, and refused naming the file.

Archive limits (uncompressed total, entry count, modelDescription/SSD size) before and
while unpacking, a falsified zip header, zip-slip names, links stored in archives, XML
that is not UTF-8 or declares entities, FMUs without a binary for this platform, and the
SSP cache (verified against its key, bounded, cleaned, never an entry in use).
docs/cosim.md, Archive limits; docs/ssp.md, The cache.
"""

from __future__ import annotations

import os
import re
import stat
import struct
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
import pythonfmu.builder  # noqa: F401  (first: an FMU run in this process would shadow it)

from orchestrator.cosim.description import (
    FMUFormatError,
    check_runnable,
    extract_fmu,
    extraction_root,
    fmu_info,
)
from orchestrator.cosim.description import archive as archive_mod
from orchestrator.cosim.master import RunOptions, prepare
from orchestrator.cosim.system import ssp_cache
from orchestrator.cosim.system import ssp_reader as ssp_mod
from orchestrator.cosim.system.errors import AssemblyError
from orchestrator.cosim.system.load import load_assembly

REPO = Path(__file__).resolve().parents[2]
FMUS = REPO / "fmus"
PLANT = FMUS / "QuadrotorPlant.fmu"
PAPER = REPO / "assemblies" / "paper.toml"
MD = "modelDescription.xml"
pytestmark = pytest.mark.skipif(not PLANT.exists(), reason="fmus/ not built")


def rebuild(src: Path, dest: Path, md=None, drop=lambda name: False, extra=()) -> Path:
    """A copy of an FMU (or SSP) with its XML edited, entries dropped or added.

    ``extra`` holds ``(ZipInfo or name, bytes)`` pairs."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if drop(info.filename):
                continue
            data = zin.read(info.filename)
            if md is not None and info.filename in (MD, "SystemStructure.ssd"):
                data = md(data)
            zout.writestr(info, data)
        for entry, data in extra:
            zout.writestr(entry, data)
    return dest


def falsify_size(path: Path, name: str, size: int) -> None:
    """Rewrite the uncompressed size of entry ``name`` in its local header and in the
    central directory (the CRC stays the true one): the headers lie."""
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        local = z.getinfo(name).header_offset
    assert raw[local:local + 4] == b"PK\x03\x04"
    struct.pack_into("<I", raw, local + 22, size)
    position = -1
    while True:
        position = raw.index(b"PK\x01\x02", position + 1)
        n = struct.unpack_from("<H", raw, position + 28)[0]
        if raw[position + 46:position + 46 + n] == name.encode():
            struct.pack_into("<I", raw, position + 24, size)
            break
    path.write_bytes(bytes(raw))


# -- limits ----------------------------------------------------------------------------


def test_a_falsified_header_is_caught_while_unpacking(tmp_path):
    """An entry whose header says 1,000 bytes but that inflates to 64 MiB: the checks
    before unpacking pass (the header lies), unpacking stops at the header's size and
    refuses the FMU naming the entry; nothing is left of the folder it was unpacking
    into, and the run is refused in prepare (before any file of a run is written)."""
    big = zipfile.ZipInfo("resources/padding.bin")
    big.compress_type = zipfile.ZIP_DEFLATED
    fmu = rebuild(PLANT, tmp_path / "QuadrotorPlant.fmu", extra=[(big, bytes(64 << 20))])
    falsify_size(fmu, "resources/padding.bin", 1000)
    assert fmu.stat().st_size < 2 << 20
    info = fmu_info(fmu)  # the directory alone looks fine: 1,000 bytes
    root = extraction_root()
    existing = set(root.glob("quadfmu_QuadrotorPlant_*"))
    with pytest.raises(FMUFormatError, match=r"QuadrotorPlant\.fmu: entry "
                       r"'resources/padding\.bin' (does not match its header|unpacks to more)"):
        extract_fmu(info.path)
    assert set(root.glob("quadfmu_QuadrotorPlant_*")) == existing
    assembly = load_assembly(PAPER, check=False).with_fmu_dir(tmp_path)
    for name in ("Trajectory", "PositionASMC", "AttitudeMFISMC"):
        (tmp_path / f"{name}.fmu").write_bytes((FMUS / f"{name}.fmu").read_bytes())
    with pytest.raises(AssemblyError, match=r"component 'plant': .*padding\.bin"):
        prepare(assembly, RunOptions(t_end=0.01))


def test_every_limit_is_held_and_adjustable(tmp_path, monkeypatch):
    """Each limit refuses an FMU over it, naming the file, the size and the variable;
    a bad value of a variable is refused naming it, its value and the rule."""
    extra = [(f"resources/f{i}.txt", b"x" * 1000) for i in range(30)]
    fmu = rebuild(PLANT, tmp_path / "Many.fmu", extra=extra)
    fmu_info(fmu)  # within the defaults
    monkeypatch.setenv("QUADFMU_MAX_ARCHIVE_ENTRIES", "20")
    with pytest.raises(FMUFormatError, match=r"Many2\.fmu: the FMU has \d+ entries, more "
                       r"than the limit of 20 \(QUADFMU_MAX_ARCHIVE_ENTRIES\)"):
        fmu_info(rebuild(fmu, tmp_path / "Many2.fmu"))
    monkeypatch.delenv("QUADFMU_MAX_ARCHIVE_ENTRIES")
    monkeypatch.setenv("QUADFMU_MAX_ARCHIVE_BYTES", "100K")
    with pytest.raises(FMUFormatError, match=r"Many3\.fmu: the FMU unpacks to .* more than "
                       r"the limit of 102400 bytes \(QUADFMU_MAX_ARCHIVE_BYTES\)"):
        fmu_info(rebuild(fmu, tmp_path / "Many3.fmu"))
    monkeypatch.setenv("QUADFMU_MAX_ARCHIVE_BYTES", "1G")
    monkeypatch.setenv("QUADFMU_MAX_XML_BYTES", "1K")
    with pytest.raises(FMUFormatError, match=r"Many4\.fmu: modelDescription\.xml unpacks to "
                       r".* more than the limit of 1024 bytes \(QUADFMU_MAX_XML_BYTES\)"):
        fmu_info(rebuild(fmu, tmp_path / "Many4.fmu"))
    for bad in ("lots", "0", "-5", "1.5G", "12T"):
        monkeypatch.setenv("QUADFMU_MAX_XML_BYTES", bad)
        with pytest.raises(FMUFormatError, match=re.escape(
                f"environment variable QUADFMU_MAX_XML_BYTES = {bad!r}: must be a whole "
                "number of bytes >= 1, or one with K, M or G")):
            fmu_info(rebuild(fmu, tmp_path / f"Bad{len(bad)}{bad[0]}.fmu"))


def test_limits_have_one_source_and_are_documented():
    """The defaults live in archive.LIMITS; docs/cosim.md names each variable and default."""
    text = (REPO / "docs" / "cosim.md").read_text()
    lim = archive_mod.limits()
    assert (lim.total, lim.entries, lim.xml) == tuple(
        v.default for v in archive_mod.LIMITS.values())
    for limit in archive_mod.LIMITS.values():
        assert limit.variable in text, limit.variable
    assert "QUADFMU_SSP_CACHE_BYTES" in (REPO / "docs" / "ssp.md").read_text()


# -- names, links, XML -----------------------------------------------------------------


@pytest.mark.parametrize("name", ["../escape.txt", "/tmp/absolute.txt",
                                  "resources/../../escape.txt", "resources\\..\\x.txt",
                                  "C:/windows.txt"])
def test_zip_slip_entries_are_refused_in_fmus_before_the_run(tmp_path, name):
    """A name that points outside the archive is refused when the FMU is read (info,
    the checks before a run), naming the FMU and the entry; nothing is written outside."""
    fmu = rebuild(PLANT, tmp_path / "Slip.fmu", extra=[(name, b"x")])
    with pytest.raises(FMUFormatError, match=rf"Slip\.fmu: unsafe entry {re.escape(repr(name))}"
                       r" in the FMU: it points outside the archive"):
        fmu_info(fmu)
    assert not (tmp_path.parent / "escape.txt").exists()


@pytest.mark.parametrize("name", ["../escape.txt", "/tmp/absolute_ssp.txt",
                                  "resources/../../escape.txt"])
def test_zip_slip_entries_are_refused_in_ssps(tmp_path, name, ssp_archive):
    bad = rebuild(ssp_archive, tmp_path / "slip.ssp", extra=[(name, b"x")])
    with pytest.raises(AssemblyError, match=rf"slip\.ssp: unsafe entry {re.escape(repr(name))}"):
        ssp_mod.read_ssp(bad, cache_dir=tmp_path / "cache")
    assert not (tmp_path.parent / "escape.txt").exists()
    assert not Path("/tmp/absolute_ssp.txt").exists()
    assert not any((tmp_path / "cache").glob("*")) if (tmp_path / "cache").exists() else True


def _link_entry(name: str, target: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    info.create_system = 3
    return info


def test_links_stored_in_archives_unpack_as_plain_files(tmp_path, ssp_archive):
    """A symbolic link stored in an FMU or an SSP (unix mode S_IFLNK) becomes a plain file
    holding the link's text, never a link to /etc/passwd."""
    fmu = rebuild(PLANT, tmp_path / "QuadrotorPlant.fmu",
                  extra=[(_link_entry("resources/passwd", "/etc/passwd"), b"/etc/passwd")])
    folder = extract_fmu(fmu)
    link = folder / "resources" / "passwd"
    assert link.is_file() and not link.is_symlink()
    assert link.read_bytes() == b"/etc/passwd"
    ssp = rebuild(ssp_archive, tmp_path / "linked.ssp",
                  extra=[(_link_entry("resources/passwd", "/etc/passwd"), b"/etc/passwd")])
    a = ssp_mod.read_ssp(ssp, cache_dir=tmp_path / "cache")
    stored = Path(a.fmu_dir) / "passwd"
    assert stored.is_file() and not stored.is_symlink()


SECRET = Path(__file__).resolve().parent / "fmu_src" / "qf_test_gain.py"  # any file we know
XXE = (b'<?xml version="1.0" encoding="UTF-8"?>\n<!DOCTYPE r [<!ENTITY x SYSTEM "'
       + SECRET.as_uri().encode() + b'">]>\n')
LAUGHS = (b'<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">'
          + b"".join(f'<!ENTITY {chr(98 + i)} "{("&" + chr(97 + i) + ";") * 10}">'.encode()
                     for i in range(9)) + b"]>\n")


def _with_prolog(prolog: bytes, entity: bytes):
    def edit(data: bytes) -> bytes:
        body = data.split(b"?>", 1)[1]
        return prolog + body.replace(b'description="', b'description="' + entity, 1)
    return edit


@pytest.mark.parametrize("prolog, entity, pattern", [
    (XXE, b"&x;", r"the document declares the entity 'x'; refused"),
    (LAUGHS, b"&j;", r"the document declares the entity 'a'; refused"),
    (b'<?xml version="1.0"?>\n<!DOCTYPE r SYSTEM "http://127.0.0.1:9/evil.dtd">\n', b"",
     r"the document refers to an external DTD \('http://127\.0\.0\.1:9/evil\.dtd'\)"),
])
def test_entities_are_never_resolved_nor_expanded(tmp_path, prolog, entity, pattern,
                                                   ssp_archive):
    """XXE, billion laughs and an external DTD in modelDescription.xml and in an SSD:
    refused naming the file, before any parser resolves or expands anything (the
    file's text never appears)."""
    secret = "self.n_steps = 0.0"  # a line of SECRET
    assert secret in SECRET.read_text()
    fmu = rebuild(PLANT, tmp_path / "Xml.fmu", md=_with_prolog(prolog, entity))
    with pytest.raises(FMUFormatError, match=r"Xml\.fmu: cannot read modelDescription\.xml: "
                       + pattern) as err:
        fmu_info(fmu)
    assert secret not in str(err.value)
    ssp = rebuild(ssp_archive, tmp_path / "xml.ssp", md=_with_prolog(prolog, entity))
    with pytest.raises(AssemblyError, match=r"xml\.ssp: SystemStructure\.ssd: " + pattern):
        ssp_mod.read_ssp(ssp, cache_dir=tmp_path / "cache")


ENCODINGS = [
    ("utf-16", None, r"is UTF-16 \(byte order mark\)"),
    ("utf-16-le", None, r"is UTF-16 or UCS-2 \(no byte order mark\)"),
    ("shift_jis", "Shift_JIS", r"declares encoding 'Shift_JIS'"),
    ("big5", "Big5", r"declares encoding 'Big5'"),
    ("euc_jp", "EUC-JP", r"declares encoding 'EUC-JP'"),
    ("latin-1", None, r"is not UTF-8 \(byte \d+"),
]


def _reencode(codec: str, declared: str | None):
    def edit(data: bytes) -> bytes:
        text = data.decode("utf-8")
        text = re.sub(r"encoding=[\"'][^\"']*[\"']", f'encoding="{declared}"' if declared else
                      'encoding="UTF-8"' if codec == "latin-1" else "", text, count=1)
        head, sep, body = text.partition("?>")
        note = "caf\u00e9" if codec == "latin-1" else "\u65e5\u672c"
        return (head + sep + f"\n<!-- {note} -->" + body).encode(codec)
    return edit


@pytest.mark.parametrize("codec, declared, pattern", ENCODINGS)
def test_xml_that_is_not_utf8_is_refused_naming_the_file(tmp_path, codec, declared, pattern,
                                                        ssp_archive):
    fmu = rebuild(PLANT, tmp_path / "Enc.fmu", md=_reencode(codec, declared))
    with pytest.raises(FMUFormatError, match=r"Enc\.fmu: cannot read modelDescription\.xml: "
                       r"the document " + pattern + r".*FMI 2\.0 requires UTF-8"):
        fmu_info(fmu)
    ssp = rebuild(ssp_archive, tmp_path / "enc.ssp", md=_reencode(codec, declared))
    with pytest.raises(AssemblyError, match=r"enc\.ssp: SystemStructure\.ssd: the document "
                       + pattern + r".*SSP 1\.0 requires UTF-8"):
        ssp_mod.read_ssp(ssp, cache_dir=tmp_path / "cache")


# -- binaries ----------------------------------------------------------------------------


@pytest.mark.parametrize("keep, has", [(lambda n: False, "none"),
                                       (lambda n: n.startswith("binaries/win64/"), "win64")])
def test_an_fmu_without_a_binary_for_this_platform_is_refused_naming_it(tmp_path, keep, has):
    fmu = rebuild(PLANT, tmp_path / "QuadrotorPlant.fmu",
                  drop=lambda n: n.startswith("binaries/") and not keep(n))
    info = fmu_info(fmu)  # readable: info describes it
    with pytest.raises(FMUFormatError, match=rf"{re.escape(str(fmu))}: no binary for this "
                       rf"platform \(linux64\): the FMU has no binaries/linux64/"
                       rf"QuadrotorPlant\.so \(it has binaries for: {has}\)"):
        check_runnable(info)


# -- the SSP cache -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def ssp_archive(tmp_path_factory) -> Path:
    from orchestrator.cosim.system.ssp_writer import write_ssp

    paper = load_assembly(PAPER, fmu_dir=FMUS)
    return write_ssp(paper, tmp_path_factory.mktemp("ssp") / "paper.ssp")


def _entries(cache: Path) -> list[Path]:
    return sorted(p for p in cache.iterdir() if not p.name.startswith("."))


def test_the_cache_is_verified_against_its_key(tmp_path, ssp_archive):
    """A cached FMU with one byte flipped, or replaced by another file of the same size,
    is not used: the entry is extracted afresh (it used to be trusted as it was)."""
    cache = tmp_path / "cache"
    a = ssp_mod.read_ssp(ssp_archive, cache_dir=cache)
    plant = Path(a.fmu_dir) / "QuadrotorPlant.fmu"
    good = plant.read_bytes()
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0x01
    plant.write_bytes(bytes(flipped))
    b = ssp_mod.read_ssp(ssp_archive, cache_dir=cache)
    assert (Path(b.fmu_dir) / "QuadrotorPlant.fmu").read_bytes() == good
    (Path(b.fmu_dir) / "QuadrotorPlant.fmu").write_bytes((FMUS / "Trajectory.fmu")
                                                        .read_bytes()[:len(good)].ljust(
                                                            len(good), b"\0"))
    c = ssp_mod.read_ssp(ssp_archive, cache_dir=cache)
    assert (Path(c.fmu_dir) / "QuadrotorPlant.fmu").read_bytes() == good
    (Path(c.fmu_dir) / "stray.txt").write_text("not in the archive")
    d = ssp_mod.read_ssp(ssp_archive, cache_dir=cache)
    assert not (Path(d.fmu_dir) / "stray.txt").exists()
    assert len(_entries(cache)) == 1


def test_a_refused_archive_leaves_nothing_in_the_cache(tmp_path, ssp_archive):
    bad = rebuild(ssp_archive, tmp_path / "refused.ssp",
                  md=lambda d: d.replace(b"<ssd:Elements>", b"<ssd:Bogus/><ssd:Elements>", 1))
    cache = tmp_path / "cache"
    with pytest.raises(AssemblyError, match=r"refused\.ssp: .*<ssd:Bogus>"):
        ssp_mod.read_ssp(bad, cache_dir=cache)
    assert list(cache.iterdir()) == []


HOLD = textwrap.dedent("""
    import sys, time
    from orchestrator.cosim.system import ssp_reader as ssp
    ssp.read_ssp(sys.argv[1], cache_dir=sys.argv[2])
    print("held", flush=True)
    time.sleep(60)
""")


def test_the_cache_is_bounded_and_never_removes_an_entry_in_use(tmp_path, ssp_archive,
                                                                monkeypatch):
    """With a bound below two entries, the least recently used entry goes when another is
    made, except the one another live process uses; stale temporary folders go too; the
    holder's entry goes once the holder is gone."""
    cache = tmp_path / "cache"
    first = rebuild(ssp_archive, tmp_path / "first.ssp")
    second = rebuild(ssp_archive, tmp_path / "second.ssp")
    third = rebuild(ssp_archive, tmp_path / "third.ssp")
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(first), str(cache)],
                              stdout=subprocess.PIPE, text=True, cwd=REPO)
    try:
        assert holder.stdout.readline().strip() == "held"
        stale = cache / ".paper-killed"
        stale.mkdir()
        os.utime(stale, (1, 1))
        size = sum(p.stat().st_size for p in _entries(cache)[0].rglob("*") if p.is_file())
        monkeypatch.setenv("QUADFMU_SSP_CACHE_BYTES", str(int(size * 1.5)))
        ssp_mod.read_ssp(second, cache_dir=cache)
        names = [p.name.split("-")[0] for p in _entries(cache)]
        assert names == ["first", "second"]  # over the bound, but first is in use
        assert not stale.exists()
        ssp_cache.release(next(p for p in _entries(cache) if p.name.startswith("second")))
        ssp_mod.read_ssp(third, cache_dir=cache)
        assert [p.name.split("-")[0] for p in _entries(cache)] == ["first", "third"]
    finally:
        holder.kill()
        holder.wait()
    removed = ssp_cache.clean_cache(cache)
    assert [p.name.split("-")[0] for p in removed] == ["first"]
    assert [p.name.split("-")[0] for p in _entries(cache)] == ["third"]


# -- what held, and must keep holding -------------------------------------------------


@pytest.mark.parametrize("source", ["%2e%2e/Trajectory.fmu", "resources/%2E%2E/%2e%2e/T.fmu",
                                    "/etc/Trajectory.fmu", "file:///etc/Trajectory.fmu",
                                    "%2Fetc%2FTrajectory.fmu"])
def test_escaped_and_absolute_ssp_sources_are_refused(tmp_path, ssp_archive, source):
    bad = rebuild(ssp_archive, tmp_path / "src.ssp", md=lambda d: d.replace(
        b'source="resources/Trajectory.fmu"', f'source="{source}"'.encode(), 1))
    with pytest.raises(AssemblyError, match=re.escape(f"source {source!r} (only relative "
                                                      "paths inside the archive)")):
        ssp_mod.read_ssp(bad, cache_dir=tmp_path / "cache")


def test_a_connection_from_an_input_is_refused(tmp_path):
    import dataclasses

    from orchestrator.cosim.system.checks import check_assembly
    from orchestrator.cosim.system.model import Connection

    a = load_assembly(PAPER, fmu_dir=FMUS, check=False)
    wrong = dataclasses.replace(a, connections=(*a.connections, Connection(
        "attitude", "plant", (("phid", "Fd_x"),))))
    with pytest.raises(AssemblyError, match=r"attitude\.phid is an input, not an output \(a "
                       r"connection runs from an output to an input\)"):
        check_assembly(wrong)


def test_two_instances_of_one_fmu_are_independent(tmp_path):
    """Two instances of QfTestGain with gains 2 and 3 on one source: each output is its
    own gain times the source, from the same library loaded once."""
    sys.path.insert(0, str(REPO / "tests" / "cosim" / "fmu_src"))
    import qf_test_build

    from orchestrator.cosim.master import run
    from orchestrator.cosim.system.model import Assembly, Component, Connection, Experiment

    built = qf_test_build.build_test_fmus()
    folder = built["source"].parent
    asm = Assembly(
        name="two", experiment=Experiment(step=0.1, t_end=1.0, ordering="gauss-seidel",
                                          order=("s", "g2", "g3")),
        components=(Component("s", built["source"].name, parameters={"y0": 1.0}),
                    Component("g2", built["gain"].name, parameters={"k": 2.0}),
                    Component("g3", built["gain"].name, parameters={"k": 3.0})),
        connections=(Connection("s", "g2", (("y", "u"),)), Connection("s", "g3", (("y", "u"),))),
        fmu_dir=folder)
    rec = run(asm)
    assert rec["s.y"].std() > 0
    # y is an interval output of QfTestGain: row k holds k * u over [t_k, t_k+1)
    np.testing.assert_allclose(rec["g2.y"][:-1], 2.0 * rec["s.y"][1:], rtol=1e-15, atol=0)
    np.testing.assert_allclose(rec["g3.y"][:-1], 3.0 * rec["s.y"][1:], rtol=1e-15, atol=0)
