"""Stack use of the firmware C: per function and along the deepest call path.

The STM32N6 stub is built with ``-fstack-usage -fcallgraph-info=su`` (arm-none-eabi-gcc): every
compiled file leaves a ``.ci`` call graph (VCG text) whose nodes carry the function's frame
("N bytes (static)" / "(dynamic)" / "(dynamic,bounded)"). ``stack_report`` keeps the functions
defined in BUILD/c and walks the graph from them: a path's depth is the sum of its frames.
Calls through function pointers are not in the graph (our C makes none; CMSIS-NN's
portable C neither); library functions compiled elsewhere (libc's memcpy) count 0 bytes and
are listed as ``unknown``.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Iterable

FUNCTION_LIMIT = 1024   # bytes per function (issue 14)
PATH_LIMIT = 4096       # bytes along the deepest call path

NODE = re.compile(r'node:\s*\{\s*title:\s*"([^"]+)"\s*label:\s*"([^"]*)"')
EDGE = re.compile(r'edge:\s*\{\s*sourcename:\s*"([^"]+)"\s*targetname:\s*"([^"]+)"')
FRAME = re.compile(r"(\d+) bytes \((\w+(?:,\w+)?)\)")


def read_call_graph(files: Iterable[Path]) -> tuple[dict[str, dict], dict[str, set[str]]]:
    """(function -> {"bytes", "kind", "file"}, caller -> callees) from gcc's .ci files."""
    nodes: dict[str, dict] = {}
    calls: dict[str, set[str]] = {}
    for path in files:
        # a static function's title is "<source path>:<name>": keep the file name only (deterministic)
        text = re.sub(r'"(?:[^":]*/)([^"/:]+:\w+)"', r'"\1"', path.read_text(errors="replace"))
        for title, label in NODE.findall(text):
            parts = label.split("\\n")
            m = FRAME.search(label)
            if m:
                nodes[title] = {"bytes": int(m.group(1)), "kind": m.group(2),
                                "file": Path(parts[1].split(":")[0]).name if len(parts) > 1 else ""}
            else:
                nodes.setdefault(title, {"bytes": 0, "kind": "unknown", "file": ""})
        for src, dst in EDGE.findall(text):
            calls.setdefault(src, set()).add(dst)
    return nodes, calls


def deepest(fn: str, nodes: dict[str, dict], calls: dict[str, set[str]], memo: dict, active: set) -> tuple[int, list]:
    if fn in memo:
        return memo[fn]
    if fn in active:   # recursion: not in our C; stop the walk rather than loop
        return 0, [fn + " (recursive)"]
    active.add(fn)
    best = (0, [])
    for callee in sorted(calls.get(fn, ())):
        best = max(best, deepest(callee, nodes, calls, memo, active), key=lambda t: t[0])
    active.discard(fn)
    memo[fn] = (nodes.get(fn, {}).get("bytes", 0) + best[0], [fn] + best[1])
    return memo[fn]


def stack_report(ci_files: Iterable[Path], own_files: set[str]) -> dict:
    """The size report's "stack": frames of the functions defined in ``own_files`` (file names) and
    of every function they reach (CMSIS-NN's too, when its .ci files are given), the deepest call
    path from any of them, and what exceeds the limits."""
    nodes, calls = read_call_graph(ci_files)
    mine = {f: n for f, n in nodes.items() if n["file"] in own_files}
    memo: dict = {}
    paths = {f: deepest(f, nodes, calls, memo, set()) for f in sorted(mine)}
    top = max(paths.items(), key=lambda kv: (kv[1][0], kv[0]), default=(None, (0, [])))
    reached, todo = set(mine), list(mine)
    while todo:
        for callee in calls.get(todo.pop(), ()):
            if callee not in reached:
                reached.add(callee)
                todo.append(callee)
    own = {f: nodes[f] for f in reached if f in nodes and nodes[f]["kind"] != "unknown"}
    return {
        "limits": {"function_bytes": FUNCTION_LIMIT, "path_bytes": PATH_LIMIT},
        "functions": [{"function": f, "bytes": n["bytes"], "kind": n["kind"], "file": n["file"]}
                      for f, n in sorted(own.items(), key=lambda kv: (-kv[1]["bytes"], kv[0]))],
        "deepest_path": {"bytes": top[1][0], "path": [{"function": g, "bytes": nodes.get(g, {}).get("bytes", 0)}
                                                      for g in top[1][1]]},
        "unknown": sorted(g for g in reached if nodes.get(g, {}).get("kind", "unknown") == "unknown"),
        "over_function_limit": sorted(f for f, n in own.items() if n["bytes"] > FUNCTION_LIMIT),
        "dynamic": sorted(f for f, n in own.items() if n["kind"].startswith("dynamic")),
        "path_over_limit": top[1][0] > PATH_LIMIT,
    }
