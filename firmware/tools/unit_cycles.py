#!/usr/bin/env python3
"""Circles between the firmware's translation units, from their object files' symbol tables.

Usage: unit_cycles.py [--nm avr-nm] OBJECT.o ...   (objects compiled with -c, one per unit)
Unit A depends on unit B when A references a symbol B defines. Each strongly connected group of
more than one unit is printed with the symbols that tie it; the last line is "unit cycles: N"
and the exit status is 1 when N > 0. `make unit-cycles` runs it on the AVR build.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path


def symbol_table(nm: str, obj: str) -> tuple[set[str], set[str]]:
    """(defined, undefined) global symbols of one object file."""
    out = subprocess.run([nm, obj], capture_output=True, text=True, check=True).stdout
    defined: set[str] = set()
    undefined: set[str] = set()
    for line in out.splitlines():
        fields = line.split()
        if len(fields) == 2 and fields[0] == "U":
            undefined.add(fields[1])
        elif len(fields) == 3 and fields[1] in "TDBRCGSVW":  # global: text, data, bss, ...
            defined.add(fields[2])
    return defined, undefined


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's algorithm, iterative; only the groups of two or more nodes."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    group = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        group.append(member)
                        if member == node:
                            break
                    if len(group) > 1:
                        groups.append(sorted(group))
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(graph[child]))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return groups


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nm", default="nm")
    parser.add_argument("objects", nargs="+")
    args = parser.parse_args()
    tables = {Path(o).stem: symbol_table(args.nm, o) for o in args.objects}
    owner = {sym: unit for unit, (defined, _) in tables.items() for sym in defined}
    graph: dict[str, set[str]] = {unit: set() for unit in tables}
    ties: dict[tuple[str, str], set[str]] = {}
    for unit, (_, undefined) in tables.items():
        for sym in undefined:
            other = owner.get(sym)
            if other is not None and other != unit:
                graph[unit].add(other)
                ties.setdefault((unit, other), set()).add(sym)
    groups = strongly_connected(graph)
    for group in groups:
        links = "; ".join(
            f"{a} -> {b}: {', '.join(sorted(ties[(a, b)]))}"
            for a in group
            for b in group
            if (a, b) in ties
        )
        print(f"cycle: {' <-> '.join(group)} ({links})")
    print(f"unit cycles: {len(groups)} ({len(tables)} units)")
    return 1 if groups else 0


if __name__ == "__main__":
    sys.exit(main())
