"""The first thing an FMU's script runs: make its own folder the home of the bundled packages.

pythonfmu FMUs in one process share one ``sys.modules`` (docs/hosts.md, Threads and several FMUs
in one process). After a host such as ``fmpy.simulate_fmu`` has run an FMU and removed its folder,
the bundled packages stay imported from that removed folder, and the next FMU could not
import a module of theirs that was not loaded yet. So every FMU's script first calls
:func:`adopt`, loaded from its own folder by file path (this module is
never taken from ``sys.modules``) before it imports anything of theirs:

- none of the bundled packages loaded: nothing to do;
- a package loaded from a folder that no longer exists: it is dropped from ``sys.modules``,
  and this FMU imports it afresh from its own folder;
- the script module itself leaves ``sys.modules`` once pythonfmu has taken its class, so
  the next instantiation, perhaps of a copy of this FMU in another folder, imports its own;
- loaded from a folder that still exists: they stay; the same-build guard
  (:mod:`fmu_base.bundle`) then refuses this FMU if that folder holds another build.

This module imports nothing but the standard library.
"""

from __future__ import annotations

import os
import sys

#: the packages bundled into every FMU, built from the same sources
PACKAGES = ("fmu_base", "plant_fmu", "controller_fmu")
#: the file beside them in an FMU's resources holding their content digest
DIGEST_FILE = "quadfmu_bundle.txt"


def home_of(module) -> str | None:
    """The folder holding a bundled package's folder (an FMU's resources), or None."""
    f = getattr(module, "__file__", None)
    if not f:
        return None
    return os.path.dirname(os.path.dirname(os.path.abspath(f)))


def adopt(script: str | None = None, importing: bool = True) -> list[str]:
    """Drop the bundled packages from ``sys.modules`` whose folders are gone.

    Parameters
    ----------
    script : str, optional
        The name of the FMU's script module.
    importing : bool
        False when pythonfmu runs the script's text again in the module it has just imported
        (its ``findClass`` does, at every ``fmi2Instantiate``): the script module then leaves
        ``sys.modules``, so the next instantiation imports it afresh from its own FMU's
        folder instead of reusing a class from another folder.

    Returns
    -------
    list of str
        The module names dropped (empty when nothing had to change).
    """
    gone = []
    for name in PACKAGES:
        mod = sys.modules.get(name)
        home = home_of(mod) if mod is not None else None
        if home and not os.path.isdir(os.path.join(home, name)):
            gone.append(name)
    # a package whose folder still exists stays: shared if it is the same build, refused
    # by the same-build guard if not
    dropped = [n for n in list(sys.modules)
               if any(n == p or n.startswith(p + ".") for p in gone)]
    if script and not importing and script in sys.modules:
        dropped.append(script)
    for n in dropped:
        del sys.modules[n]
    return dropped
