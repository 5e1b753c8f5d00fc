"""A* over a weighted graph (thesis Algorithm 1), shared by methods A and B."""
from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable, Hashable, Iterable, Mapping

__all__ = ["astar"]

Node = Hashable


def astar(
    neighbours: Callable[[Node], Iterable[tuple[Node, float]]] | Mapping[Node, Iterable[tuple[Node, float]]],
    start: Node,
    goal: Node,
    heuristic: Callable[[Node], float] = lambda n: 0.0,
) -> tuple[list[Node], float] | None:
    """Shortest path from ``start`` to ``goal``, or None when the goal cannot be reached.

    ``neighbours(n)`` (or ``neighbours[n]``) yields ``(m, cost)`` pairs with cost >= 0. ``heuristic`` must not
    overestimate the remaining cost (admissible), which makes the returned path optimal. Ties are broken by
    insertion order, so the result is deterministic.
    """
    nb = neighbours.__getitem__ if isinstance(neighbours, Mapping) else neighbours
    counter = itertools.count()
    g = {start: 0.0}
    parent: dict[Node, Node] = {}
    open_heap = [(heuristic(start), next(counter), start)]
    closed: set[Node] = set()
    while open_heap:
        _, _, node = heapq.heappop(open_heap)
        if node in closed:
            continue
        if node == goal:
            path = [node]
            while node in parent:
                node = parent[node]
                path.append(node)
            return path[::-1], g[goal]
        closed.add(node)
        for nxt, cost in nb(node):
            if cost < 0:
                raise ValueError(f"A*: negative edge cost {cost} from {node!r} to {nxt!r}")
            cand = g[node] + cost
            if nxt not in closed and cand < g.get(nxt, float("inf")):
                g[nxt] = cand
                parent[nxt] = node
                heapq.heappush(open_heap, (cand + heuristic(nxt), next(counter), nxt))
    return None
