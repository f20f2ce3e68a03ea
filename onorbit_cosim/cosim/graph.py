"""Connection graph: port wiring, feedthrough dependencies, orders and algebraic loops."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from .slave import Slave


class GraphError(Exception):
    """A wiring mistake (unknown port, size mismatch, algebraic loop...)."""


@dataclass(frozen=True)
class Connection:
    """``src.src_port[src_slice] -> dst.dst_port[dst_slice]`` (slices of vector ports)."""

    src: str
    src_port: str
    dst: str
    dst_port: str
    src_slice: tuple[int, int] | None = None  # [start, stop) element range
    dst_slice: tuple[int, int] | None = None
    text: str = ""

    def __str__(self) -> str:
        if self.text:
            return self.text

        def fmt(s, p, r):
            return f"{s}.{p}" + (f"[{r[0]}:{r[1]}]" if r else "")

        return f"{fmt(self.src, self.src_port, self.src_slice)} -> " + fmt(
            self.dst, self.dst_port, self.dst_slice
        )


def strongly_connected_components(nodes: Sequence, edges: Mapping) -> list[list]:
    """Tarjan's algorithm, iterative; components in reverse topological order."""
    index: dict = {}
    low: dict = {}
    on_stack: set = set()
    stack: list = []
    out: list[list] = []
    counter = 0
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(edges.get(root, ())))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            advanced = False
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(edges.get(w, ()))))
                    advanced = True
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(comp)
    return out


def find_cycle(component: list, edges: Mapping) -> list:
    """One cycle through the nodes of a strongly connected component."""
    members = set(component)
    start = component[0]
    path = [start]
    seen = {start: 0}
    node = start
    while True:
        nxt = next(w for w in edges.get(node, ()) if w in members)
        if nxt in seen:
            return path[seen[nxt]:] + [nxt]
        seen[nxt] = len(path)
        path.append(nxt)
        node = nxt


class ConnectionGraph:
    """Validated wiring of a set of slaves (ports must be final)."""

    def __init__(self, slaves: Mapping[str, Slave], connections: Sequence[Connection]):
        self.slaves = dict(slaves)
        self.connections = list(connections)
        self._validate()

    def _validate(self) -> None:
        from .slave import suggest

        fed: dict[tuple[str, str], list[tuple[int, int, Connection]]] = {}
        for c in self.connections:
            for role, sname, pname, want in (
                ("source", c.src, c.src_port, "output"),
                ("destination", c.dst, c.dst_port, "input"),
            ):
                if sname not in self.slaves:
                    raise GraphError(
                        f"connection '{c}': unknown slave {sname!r}"
                        + suggest(sname, self.slaves)
                        + f"; slaves are {sorted(self.slaves)}"
                    )
                s = self.slaves[sname]
                names = {p.name: p for p in s.port_list()}
                if pname not in names:
                    cands = [p.name for p in s.port_list() if p.causality == want]
                    raise GraphError(
                        f"connection '{c}': slave {sname!r} has no {want} port {pname!r}"
                        + suggest(pname, cands)
                        + f"; its {want}s are {cands}"
                    )
                if names[pname].causality != want:
                    raise GraphError(
                        f"connection '{c}': {sname}.{pname} is an {names[pname].causality}, "
                        f"but the {role} of a connection must be an {want}"
                    )
            sp = self.slaves[c.src].port(c.src_port)
            dp = self.slaves[c.dst].port(c.dst_port)
            s0, s1 = c.src_slice or (0, sp.size)
            d0, d1 = c.dst_slice or (0, dp.size)
            for label, port, a, b in (("source", sp, s0, s1), ("destination", dp, d0, d1)):
                if not (0 <= a < b <= port.size):
                    raise GraphError(
                        f"connection '{c}': {label} range [{a}:{b}] is outside the port "
                        f"{port.name!r} of size {port.size}"
                    )
            if s1 - s0 != d1 - d0:
                raise GraphError(
                    f"connection '{c}': size mismatch: {s1 - s0} source elements "
                    f"({c.src}.{c.src_port}, size {sp.size}) into {d1 - d0} destination "
                    f"elements ({c.dst}.{c.dst_port}, size {dp.size}); use index ranges "
                    "such as a.y[0:3] -> b.u"
                )
            if sp.type != dp.type:
                raise GraphError(
                    f"connection '{c}': type mismatch: {c.src}.{c.src_port} is a "
                    f"{sp.type} port, {c.dst}.{c.dst_port} a {dp.type} port; connections "
                    "join ports of the same type"
                )
            if not units_compatible(sp.unit, dp.unit):
                raise GraphError(
                    f"connection '{c}': unit mismatch: {c.src}.{c.src_port} is in "
                    f"{sp.unit!r}, {c.dst}.{c.dst_port} expects {dp.unit!r}"
                )
            for a, b, other in fed.get((c.dst, c.dst_port), []):
                if max(a, d0) < min(b, d1):
                    raise GraphError(
                        f"connection '{c}': elements of {c.dst}.{c.dst_port} are already "
                        f"driven by '{other}'"
                    )
            fed.setdefault((c.dst, c.dst_port), []).append((d0, d1, c))
        self.fed = fed

    # ------------------------------------------------------------------ coverage
    def unconnected_inputs(self) -> list[tuple[str, str]]:
        """Inputs (or parts of them) that no connection drives."""
        out = []
        for sname, s in self.slaves.items():
            for p in s.inputs():
                covered = [0] * p.size
                for a, b, _ in self.fed.get((sname, p.name), []):
                    for i in range(a, b):
                        covered[i] = 1
                if not all(covered):
                    out.append((sname, p.name))
        return out

    # ------------------------------------------------------------- dependencies
    def output_dependency_edges(self) -> dict[tuple[str, str], list[tuple[str, str]]]:
        """Edges between outputs: ``(a, y) -> (b, z)`` if z depends directly on an input
        of b that y drives. A cycle here is an algebraic loop."""
        edges: dict[tuple[str, str], list[tuple[str, str]]] = {}
        for c in self.connections:
            dst = self.slaves[c.dst]
            for out in dst.outputs():
                deps = out.depends_on
                if deps is None or c.dst_port in deps:
                    edges.setdefault((c.src, c.src_port), []).append((c.dst, out.name))
        return edges

    def algebraic_loops(self) -> list[list[tuple[str, str]]]:
        edges = self.output_dependency_edges()
        nodes = [(s, p.name) for s, sl in self.slaves.items() for p in sl.outputs()]
        loops = []
        for comp in strongly_connected_components(nodes, edges):
            if len(comp) > 1 or comp[0] in edges.get(comp[0], ()):
                loops.append(find_cycle(comp, edges))
        return loops

    @staticmethod
    def describe_loop(cycle: list[tuple[str, str]]) -> str:
        return " -> ".join(f"{s}.{p}" for s, p in cycle)

    def feedthrough_slaves(self) -> set[str]:
        """Slaves with at least one output that depends directly on a connected input."""
        out = set()
        for c in self.connections:
            for o in self.slaves[c.dst].outputs():
                if o.depends_on is None or c.dst_port in o.depends_on:
                    out.add(c.dst)
        return out

    def slave_order(self, preferred: Sequence[str] | None = None) -> list[str]:
        """Gauss-Seidel order: sources before destinations; within a feedback cycle, the
        order of ``preferred`` (the scenario's order)."""
        names = list(preferred or self.slaves)
        rank = {n: i for i, n in enumerate(names)}
        edges: dict[str, list[str]] = {}
        for c in self.connections:
            if c.src != c.dst:
                edges.setdefault(c.src, []).append(c.dst)
        comps = strongly_connected_components(names, edges)[::-1]  # topological
        # Kahn-like stable ordering of the condensation, ties broken by scenario order.
        comp_of = {n: i for i, comp in enumerate(comps) for n in comp}
        succ: dict[int, set[int]] = {i: set() for i in range(len(comps))}
        indeg = [0] * len(comps)
        for a, bs in edges.items():
            for b in bs:
                ca, cb = comp_of[a], comp_of[b]
                if ca != cb and cb not in succ[ca]:
                    succ[ca].add(cb)
                    indeg[cb] += 1
        ready = sorted(
            (i for i in range(len(comps)) if indeg[i] == 0),
            key=lambda i: min(rank[n] for n in comps[i]),
        )
        order: list[str] = []
        while ready:
            i = ready.pop(0)
            order.extend(self._order_cycle(comps[i], edges, rank))
            for j in sorted(succ[i]):
                indeg[j] -= 1
                if indeg[j] == 0:
                    ready.append(j)
            ready.sort(key=lambda k: min(rank[n] for n in comps[k]))
        return order

    def _order_cycle(self, comp: list[str], edges: Mapping, rank: Mapping) -> list[str]:
        """Order inside a feedback cycle: repeatedly take a slave none of whose remaining
        sources is left; when every one has a source left, break the cycle at the
        first-listed slave without direct feedthrough (its output does not need the others'
        new values), else at the first-listed slave."""
        if len(comp) == 1:
            return list(comp)
        left = sorted(comp, key=rank.__getitem__)
        ft = self.feedthrough_slaves()
        out: list[str] = []
        while left:
            inside = set(left)
            free = [n for n in left
                    if not any(n in edges.get(m, ()) for m in inside if m != n)]
            if not free:
                free = [n for n in left if n not in ft] or left
            out.append(free[0])
            left.remove(free[0])
        return out

    def feedthrough_order(self) -> list[str]:
        """Order in which to refresh direct-feedthrough outputs at a communication point
        (topological on the output dependency graph; loops are kept together)."""
        edges: dict[str, list[str]] = {}
        for (a, _), targets in self.output_dependency_edges().items():
            for b, _ in targets:
                edges.setdefault(a, []).append(b)
        names = list(self.slaves)
        comps = strongly_connected_components(names, edges)[::-1]
        ft = self.feedthrough_slaves()
        return [n for comp in comps for n in comp if n in ft]


def units_compatible(a: str, b: str) -> bool:
    """Equal unit strings, or either side dimensionless/unspecified ('' or '1')."""
    na, nb = (a or "1").strip(), (b or "1").strip()
    return na == nb or na == "1" or nb == "1"
