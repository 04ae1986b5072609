#!/usr/bin/env python3
"""No import circle between the modules of a crate (ARCHITECTURE.md, "Crates and their
arrows"): each top-level module of each crate's src/ is a node, an edge `a -> b` is a
`crate::b` path written in module `a` (a `use` or a path in code; comments and a module's
own tests are left out), and a cycle among them fails with the modules it runs through.
Submodules count as their top-level module, which is where a circle would bite."""
import os
import re
import sys

ROOT = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "crates")
PATH = re.compile(r"\bcrate::([a-z_][a-z0-9_]*)")


def top_module(src, path):
    rel = os.path.relpath(path, src).replace(os.sep, "/")
    head = rel.split("/")[0]
    return head[:-3] if head.endswith(".rs") else head


def code_of(text):
    text = re.split(r"\n#\[cfg\(test\)\]\s*\nmod tests", text)[0]
    return "\n".join(line.split("//")[0] for line in text.split("\n"))


def cycle(graph):
    state, stack = {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state:
                found = visit(m)
                if found:
                    return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def main():
    failed = False
    for crate in sorted(os.listdir(ROOT)):
        src = os.path.join(ROOT, crate, "src")
        if not os.path.isdir(src):
            continue
        graph = {}
        for dirpath, _, files in os.walk(src):
            for f in files:
                if not f.endswith(".rs") or f in ("lib.rs", "main.rs"):
                    continue
                path = os.path.join(dirpath, f)
                a = top_module(src, path)
                if f == "tests.rs" or "/tests/" in path.replace(os.sep, "/"):
                    continue
                with open(path, encoding="utf-8") as fh:
                    for b in PATH.findall(code_of(fh.read())):
                        if b != a:
                            graph.setdefault(a, set()).add(b)
        found = cycle(graph)
        if found:
            print(f"[imports] FAILED: {crate}: modules import each other in a circle: {' -> '.join(found)}")
            failed = True
    if not failed:
        print("[imports] no import circle between the modules of any crate")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
