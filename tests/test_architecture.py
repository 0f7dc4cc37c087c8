"""The rooms of the code and the one-way arrows between them, read from the imports (AST).

- No import cycle among the project's modules (every import counts, also one inside a
  function: a lazy import is still an arrow).
- The co-simulation core (``orchestrator.cosim``) imports nothing of the paper's studies,
  the build, the CLI or the packages bundled into our FMUs: it runs anybody's FMUs.
- The bundled packages (``fmu_base``, ``plant_fmu``, ``controller_fmu``) import nothing of
  ``orchestrator`` (an FMU carries only them).
- The studies never import the CLI (the CLI is on top).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BUNDLED = ("fmu_base", "plant_fmu", "controller_fmu")
ROOTS = {"orchestrator": REPO / "orchestrator", **{b: REPO / "src" / b for b in BUNDLED}}


def _modules() -> dict[str, Path]:
    mods = {}
    for folder in ROOTS.values():
        for path in folder.rglob("*.py"):
            rel = path.relative_to(folder.parent).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts.pop()
            mods[".".join(parts)] = path
    return mods


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The project module an imported dotted name refers to (longest known prefix)."""
    parts = name.split(".")
    while parts:
        cand = ".".join(parts)
        if cand in MODULES:
            return cand
        parts.pop()
    return None


def _imports(mod: str, path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    package = mod if is_pkg else mod.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            names = [f"{stem}.{a.name}" for a in node.names] + [stem]
        else:
            continue
        for n in names:
            target = _resolve(n)
            if target and target != mod:
                found.add(target)
    return found


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def _find_cycle() -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for t in sorted(GRAPH[m]):
            if state.get(t) == 1:
                return stack[stack.index(t):] + [t]
            if t not in state:
                cyc = visit(t)
                if cyc:
                    return cyc
        state[m] = 2
        stack.pop()
        return None

    for m in sorted(GRAPH):
        if m not in state:
            cyc = visit(m)
            if cyc:
                return cyc
    return None


def test_the_project_has_modules_to_check():
    assert "orchestrator.cosim.master" in MODULES and "fmu_base.slave" in MODULES
    assert "orchestrator.cosim.master" in GRAPH["orchestrator.study.common"]


def test_no_import_cycle():
    cycle = _find_cycle()
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("room, forbidden", [
    ("orchestrator.cosim", ("orchestrator.study", "orchestrator.fmubuild", "orchestrator.cli",
                            "orchestrator.signals", *BUNDLED)),
    ("orchestrator.study", ("orchestrator.cli",)),
    ("orchestrator.fmubuild", ("orchestrator.study", "orchestrator.cli")),
    *[(b, ("orchestrator",)) for b in BUNDLED],
])
def test_arrows_point_one_way(room, forbidden):
    bad = sorted(
        f"{m} imports {t}"
        for m, targets in GRAPH.items() if m == room or m.startswith(room + ".")
        for t in targets if any(t == f or t.startswith(f + ".") for f in forbidden)
    )
    assert not bad, f"{room} must not import {forbidden}:\n" + "\n".join(bad)


def test_the_check_sees_a_cycle_and_a_wrong_arrow():
    """The checks can fail: a made-up arrow back from the core is caught by both."""
    global GRAPH
    real = GRAPH
    GRAPH = {m: set(t) for m, t in real.items()}
    GRAPH["orchestrator.cosim.master"].add("orchestrator.study.common")
    try:
        assert _find_cycle() is not None
        with pytest.raises(AssertionError, match="must not import"):
            test_arrows_point_one_way("orchestrator.cosim", ("orchestrator.study",))
    finally:
        GRAPH = real


#: The host side that may own the process: install signal handlers, end it at once.
SIGNAL_OWNERS = ("orchestrator.signals", "orchestrator.cli")


def _process_calls(path: Path) -> list[str]:
    """``signal.signal(...)`` and ``os._exit(...)`` calls in a module (by attribute or by a
    name imported from those modules)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    bare = {a.asname or a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
            and n.module in ("signal", "os") for a in n.names if a.name in ("signal", "_exit")}
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and (
                (f.value.id, f.attr) in (("signal", "signal"), ("os", "_exit"))):
            found.append(f"{f.value.id}.{f.attr} at line {node.lineno}")
        elif isinstance(f, ast.Name) and f.id in bare:
            found.append(f"{f.id} at line {node.lineno}")
    return found


def test_signal_handlers_and_exit_only_beside_the_cli():
    """The library installs no signal handler and never ends the process: only the CLI's
    side (orchestrator/signals.py, cli.py) calls signal.signal or os._exit."""
    bad = [f"{m}: {call}" for m, path in sorted(MODULES.items())
           if m.startswith("orchestrator") and m not in SIGNAL_OWNERS
           for call in _process_calls(path)]
    assert not bad, "only the CLI's side may handle signals or exit:\n" + "\n".join(bad)
    assert _process_calls(MODULES["orchestrator.signals"])  # the scan sees them


def test_no_module_over_700_lines():
    long = sorted(f"{m}: {n} lines" for m, path in MODULES.items()
                  if m.startswith("orchestrator")
                  and (n := len(path.read_text().splitlines())) > 700)
    assert not long, "modules over 700 lines:\n" + "\n".join(long)


def _private_imports(path: Path) -> list[str]:
    """``from X import _name`` of a project module X in one file (a private name crossing
    modules: make it public, or keep the helper where it is used)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and (node.level or _resolve(node.module or "")):
            found += [f"{a.name} from {'.' * node.level}{node.module or ''} at line "
                      f"{node.lineno}" for a in node.names
                      if a.name.startswith("_") and not a.name.startswith("__")]
    return found


def test_no_private_name_imported_across_modules():
    bad = [f"{m}: {imp}" for m, path in sorted(MODULES.items())
           for imp in _private_imports(path)]
    assert not bad, "private names imported across modules:\n" + "\n".join(bad)


def test_the_private_import_check_sees_one(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("from orchestrator.study.verbs import _shown\nfrom . import _x\n")
    assert len(_private_imports(probe)) == 2
