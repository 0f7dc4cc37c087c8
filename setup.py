"""The build hook that puts the data every verb uses into the wheel (docs/install.md).

The project's configuration is pyproject.toml; this file only adds one step to
``build_py``: the files of :data:`orchestrator.resources.LAYOUT` (the FMUs, assemblies,
studies and regression references, kept at the top of the checkout) are copied to
``orchestrator/_data/<kind>/`` in the build, where :mod:`orchestrator.resources` finds
them in an installed copy. MANIFEST.in puts the same files into the sdist, so a wheel
built from the sdist holds what one built from the checkout holds.
"""

import importlib.util
import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


def _layout():
    """LAYOUT, read from orchestrator/resources.py by path (the package's own imports
    need the dependencies, which the build does not have)."""
    spec = importlib.util.spec_from_file_location("_quadfmu_resources",
                                                  HERE / "orchestrator" / "resources.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.PACKAGED, module.LAYOUT


class BuildPyWithData(build_py):
    """build_py, then the data files under orchestrator/_data/."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):  # an editable install reads the checkout
            return
        packaged, layout = _layout()
        for kind, (folder, patterns) in layout.items():
            source = HERE / folder
            files = sorted({p for pattern in patterns for p in source.glob(pattern)
                            if p.is_file()})
            if not files:
                raise SystemExit(f"setup.py: no {' '.join(patterns)} in {source}: the wheel "
                                 f"would ship without its {kind}")
            target = Path(self.build_lib) / "orchestrator" / packaged / kind
            if target.exists():  # a file removed from the checkout must not linger
                shutil.rmtree(target)
            target.mkdir(parents=True)
            for path in files:
                shutil.copyfile(path, target / path.name)


setup(cmdclass={"build_py": BuildPyWithData})
