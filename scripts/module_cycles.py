#!/usr/bin/env python3
"""Fails when the library's modules import each other in a cycle.

    scripts/module_cycles.py [crates/droplet/src]

A module is a top-level file or folder of the library (`src/scene/` is `scene`). Its
imports are the `crate::NAME` paths outside comments and outside the `#[cfg(test)]`
tail of each file (tests may reach anywhere). Prints the layering found and any cycle.
"""
import collections
import pathlib
import re
import sys


def imports(src):
    graph = collections.defaultdict(set)
    for path in sorted(src.rglob("*.rs")):
        module = path.relative_to(src).parts[0].removesuffix(".rs")
        if module in ("lib", "main", "test_support"):
            continue
        for line in path.read_text().split("#[cfg(test)]")[0].splitlines():
            if line.lstrip().startswith("//"):
                continue
            for name in re.findall(r"crate::([a-z_0-9]+)", line):
                is_module = (src / name).is_dir() or (src / f"{name}.rs").exists()
                if is_module and name != module:
                    graph[module].add(name)
        graph.setdefault(module, set())
    return graph


def cycles(graph):
    found, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        stack.append(node)
        for dep in sorted(graph[node]):
            if state.get(dep) == "open":
                found.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep, stack)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    return found


def main():
    src = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "crates/droplet/src")
    graph = imports(src)
    for module in sorted(graph):
        print(f"{module:>12} -> {', '.join(sorted(graph[module])) or '-'}")
    found = cycles(graph)
    for cycle in found:
        print("import cycle: " + " -> ".join(cycle), file=sys.stderr)
    sys.exit(1 if found else 0)


if __name__ == "__main__":
    main()
