"""Direct feedthrough between the components of an assembly: loops and propagation order.

An output depends directly on the inputs that its FMU's ``ModelStructure`` declares (no
``dependencies`` attribute: every input, FMI 2.0's default), unless the assembly marks the
component ``feedthrough = false``. Only connected inputs matter here. Signals run from an
output to the inputs it is connected to, and inside a component from an input to the
outputs that depend on it; a cycle of such hops is an algebraic loop, refused before
anything is instantiated (:func:`find_loop`). Without a cycle the graph orders the
propagation (:func:`propagation`): set the inputs, re-read the outputs that depend on
them, downstream first-to-last, so one pass leaves every value consistent.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

__all__ = ["PortOp", "find_loop", "format_loop", "propagation"]

#: Component -> output -> the connected inputs it depends on (only outputs with some).
Feedthrough = Mapping[str, Mapping[str, tuple[str, ...]]]
#: Component -> input -> (source component, source output).
Sources = Mapping[str, Mapping[str, tuple[str, str]]]


@dataclass(frozen=True)
class PortOp:
    """One step of a propagation: set some inputs of a component, or read some outputs.

    Attributes
    ----------
    kind : str
        ``"set"`` (from the current values of the inputs' sources) or ``"get"``.
    component : str
    names : tuple of str
        The inputs set or the outputs read.
    """

    kind: str
    component: str
    names: tuple[str, ...]


def _successors(feedthrough: Feedthrough, sources: Sources):
    """Edges between feedthrough outputs: (c, o) -> [(c2, o2, input of c2)]."""
    readers: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for comp, inputs in sources.items():
        for inp, src in inputs.items():
            readers.setdefault(src, []).append((comp, inp))
    edges: dict[tuple[str, str], list[tuple[str, str, str]]] = {}
    for comp, outs in feedthrough.items():
        for out in outs:
            nxt = []
            for reader, inp in readers.get((comp, out), ()):
                for out2, deps in feedthrough.get(reader, {}).items():
                    if inp in deps:
                        nxt.append((reader, out2, inp))
            edges[(comp, out)] = nxt
    return edges


def find_loop(feedthrough: Feedthrough, sources: Sources) -> list[tuple[str, str, str, str]] | None:
    """A cycle of direct feedthrough, if there is one.

    Returns
    -------
    list of (str, str, str, str) or None
        The hops of the cycle as (component, output, next component, its input): the
        output feeds that input, and the next hop's output depends on it.
    """
    edges = _successors(feedthrough, sources)
    state: dict[tuple[str, str], int] = {}  # 1: on the stack, 2: done
    for start in edges:
        if state.get(start):
            continue
        stack = [(start, iter(edges[start]))]
        path = [start]
        state[start] = 1
        while stack:
            node, children = stack[-1]
            child = next(children, None)
            if child is None:
                stack.pop()
                path.pop()
                state[node] = 2
                continue
            target = (child[0], child[1])
            if state.get(target) == 1:
                cycle = path[path.index(target):] + [target]
                return _hops(cycle, edges)
            if not state.get(target):
                state[target] = 1
                stack.append((target, iter(edges[target])))
                path.append(target)
    return None


def _hops(cycle, edges) -> list[tuple[str, str, str, str]]:
    hops = []
    for node, nxt in zip(cycle, cycle[1:], strict=False):
        inp = next(i for c, o, i in edges[node] if (c, o) == nxt)
        hops.append((node[0], node[1], nxt[0], inp))
    return hops


def format_loop(hops: Sequence[tuple[str, str, str, str]]) -> str:
    """The message naming a cycle FMU by FMU and port by port."""
    parts = []
    for i, (comp, out, nxt, inp) in enumerate(hops):
        out2 = hops[(i + 1) % len(hops)][1]
        parts.append(f"{comp}.{out} -> {nxt}.{inp} ({nxt}.{out2} depends on {inp})")
    return (
        "algebraic loop (a cycle of direct feedthrough with no delay): " + "; ".join(parts)
        + ". Break it with a component whose outputs do not depend on its inputs; mark a "
        "component 'feedthrough = false' only if its FMU really has none"
    )


def propagation(
    feedthrough: Feedthrough, sources: Sources, order: Sequence[str], every_input: bool
) -> tuple[PortOp, ...]:
    """The order in which to set inputs and re-read outputs (the graph has no cycle).

    Parameters
    ----------
    feedthrough : Mapping
        Component -> output -> the connected inputs it depends on.
    sources : Mapping
        Component -> input -> (source component, source output).
    order : sequence of str
        Component order, used to break ties.
    every_input : bool
        Set every connected input (initialisation); otherwise only the inputs on which a
        feedthrough output depends (after a step).

    Returns
    -------
    tuple of PortOp
        Consecutive operations of one kind on one component merged.
    """
    rank = {c: i for i, c in enumerate(order)}
    deps_of = {(c, o): deps for c, outs in feedthrough.items() for o, deps in outs.items()}
    needed = {(c, i) for (c, _), deps in deps_of.items() for i in deps}
    inputs = [(c, i) for c in order for i in sources.get(c, {})
              if every_input or (c, i) in needed]
    nodes = [("set", c, i) for c, i in inputs] + [("get", c, o) for c, o in deps_of]
    preds: dict[tuple, set] = {n: set() for n in nodes}
    for kind, comp, name in nodes:
        if kind == "set":
            src = sources[comp][name]
            if src in deps_of:
                preds[("set", comp, name)].add(("get", *src))
        else:
            for inp in deps_of[(comp, name)]:
                preds[("get", comp, name)].add(("set", comp, inp))
    done: list[tuple] = []
    ready = sorted((n for n in nodes if not preds[n]), key=lambda n: _key(n, rank))
    while ready:
        node = ready.pop(0)
        done.append(node)
        for other in nodes:
            if node in preds[other]:
                preds[other].discard(node)
                if not preds[other]:
                    ready.append(other)
        ready.sort(key=lambda n: _key(n, rank, done[-1]))
    return _merge(done)


def _key(node, rank, last=None):
    kind, comp, _ = node
    same = 0 if last is not None and (last[0], last[1]) == (kind, comp) else 1
    return (same, rank.get(comp, 0), kind != "set")


def _merge(nodes) -> tuple[PortOp, ...]:
    ops: list[PortOp] = []
    for kind, comp, name in nodes:
        if ops and (ops[-1].kind, ops[-1].component) == (kind, comp):
            ops[-1] = PortOp(kind, comp, (*ops[-1].names, name))
        else:
            ops.append(PortOp(kind, comp, (name,)))
    return tuple(ops)
