"""Build the master's test FMUs (helper for the tests and the benchmark, not an FMU).

:func:`build_test_fmus` builds ``QfTestSource``, ``QfTestGain``, ``QfTestLatch`` and
``QfTestFault`` (fails on purpose) with pythonfmu into a folder, once per process, and
adds the quadfmu ``Timing`` vendor annotation (:func:`add_timing_annotation`) for their
interval outputs: the gain's commands ``y`` and ``z`` and the latch's applied input
``a_act``. Every output is declared ``dependencies=""`` (no direct feedthrough): pythonfmu
writes no dependencies, which FMI 2.0 reads as "every input".
"""

from __future__ import annotations

import atexit
import re
import shutil
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: Script stem -> (FMU file name, interval outputs).
TEST_FMUS = {
    "qf_test_source": ("QfTestSource.fmu", ()),
    "qf_test_gain": ("QfTestGain.fmu", ("y", "z")),
    "qf_test_latch": ("QfTestLatch.fmu", ("a_act",)),
    "qf_test_fault": ("QfTestFault.fmu", ()),
}

_built: dict[str, Path] = {}


def add_timing_annotation(fmu: Path, interval: tuple[str, ...] | list[str]) -> None:
    """Rewrite ``modelDescription.xml`` inside ``fmu``: a quadfmu Timing annotation (when
    ``interval`` names outputs) and ``dependencies=""`` on every output.

    The ``<VendorAnnotations>`` element goes where FMI 2.0 puts it: before
    ``<ModelVariables>``.
    """
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as archive:
        entries = [(info, archive.read(info.filename)) for info in archive.infolist()]
    annotation = (
        '<VendorAnnotations><Tool name="quadfmu">'
        f'<Timing interval="{" ".join(interval)}"/></Tool></VendorAnnotations>\n\t'
    )
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as archive:
        for info, data in entries:
            if info.filename == "modelDescription.xml":
                text = data.decode("utf-8")
                assert "<ModelVariables>" in text and "VendorAnnotations" not in text
                if interval:
                    text = text.replace("<ModelVariables>", annotation + "<ModelVariables>", 1)
                data = re.sub(r'<Unknown index="(\d+)"\s*/>',
                              r'<Unknown index="\1" dependencies=""/>', text)
            archive.writestr(info, data)
    tmp.replace(fmu)


def build_test_fmus(dest: Path | None = None) -> dict[str, Path]:
    """Build the test FMUs (once per process): {"source"|"gain"|"latch"|"fault": path}.

    Parameters
    ----------
    dest : Path, optional
        Folder for the FMUs; by default a temporary folder removed at exit. Only the
        first call's folder is used.
    """
    if not _built:
        from pythonfmu.builder import FmuBuilder

        if dest is None:
            dest = Path(tempfile.mkdtemp(prefix="quadfmu_test_fmus_"))
            atexit.register(shutil.rmtree, dest, True)
        dest = Path(dest)
        dest.mkdir(parents=True, exist_ok=True)
        for stem, (name, interval) in TEST_FMUS.items():
            path = Path(FmuBuilder.build_FMU(HERE / f"{stem}.py", dest=dest))
            assert path.name == name, path
            add_timing_annotation(path, interval)
            _built[stem.removeprefix("qf_test_")] = path
    return dict(_built)
