"""CLI start-up: ``smr-viz --help``, ``smr-viz scenarios`` and a warm ``smr-viz simulate switching``, this tree against
the baseline's, in paired runs.

    python bench/cli_startup.py [--repeats 7] [--baseline REV]

Each command is run as ``python -m smr_viz ...`` in a fresh process, alternately from this tree and from a git
worktree of the baseline commit (default: main before the fast-start work), after one unmeasured run of each (numba's
cache filled, the files in the page cache). Prints the best and the median wall time of each, their ratio, and what
the new code imports (``python -X importtime``: the largest imports of each command). Exit status 0 always.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _common import BASE_COMMIT, ROOT, baseline_tree, describe, machine_header, tree_env

COMMANDS = {"--help": ["--help"], "scenarios": ["scenarios"], "simulate switching": ["simulate", "switching"]}
GOALS = {"--help": 0.3, "scenarios": 0.3, "simulate switching": 1.0}


CPU: dict[str, list[float]] = {}  # (tree, command) -> CPU s (user + system) of each measured run


def run(tree: Path, args: list[str]) -> float:
    """Wall s of one run (its CPU s is kept in CPU: the steadier figure on a shared machine)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "smr_viz", *args], cwd=tree, env=tree_env(tree), capture_output=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU.setdefault(f"{tree} {args}", []).append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    return wall


def top_imports(tree: Path, args: list[str], n: int = 6) -> str:
    err = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "smr_viz", *args], cwd=tree, env=tree_env(tree), capture_output=True,
        text=True,
    ).stderr  # fmt: skip
    rows = []
    for line in err.splitlines():
        if line.startswith("import time:") and "|" in line:
            _, cum, name = (c.strip() for c in line[len("import time:") :].split("|"))
            if cum.isdigit() and not name.startswith(" "):
                rows.append((int(cum), name))
    top = [r for r in rows if r[1].split(".")[0] in ("numpy", "numba", "scipy", "smr_viz", "tqdm", "orjson")]
    return ", ".join(f"{name} {us / 1000:.0f} ms" for us, name in sorted(top, reverse=True)[:n]) or "(none)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--baseline", default=BASE_COMMIT)
    args = ap.parse_args()
    print(machine_header("cli_startup: smr-viz start-up, this tree vs the baseline, paired runs"))
    with baseline_tree(args.baseline) as base:
        trees = {"new": ROOT, "baseline": base}
        print(f"new: {describe(ROOT)}; baseline: {describe(base)}")
        for cmd in COMMANDS.values():  # warm: numba's cache (the baseline compiles here), the page cache
            for tree in trees.values():
                run(tree, cmd)
        print(f"\n{'command':<20} {'new best/median s':>18} {'baseline best/median s':>23} {'ratio':>6}   goal")
        for label, cmd in COMMANDS.items():
            times: dict[str, list[float]] = {"new": [], "baseline": []}
            for _ in range(args.repeats):
                for name, tree in trees.items():
                    times[name].append(run(tree, cmd))
            new, old = times["new"], times["baseline"]
            goal = GOALS[label]
            verdict = "met" if min(new) <= goal else "NOT met"
            cpu_new = statistics.median(CPU[f"{ROOT} {cmd}"][-args.repeats :])
            cpu_old = statistics.median(CPU[f"{base} {cmd}"][-args.repeats :])
            print(
                f"{label:<20} {min(new):>8.3f} / {statistics.median(new):<8.3f} {min(old):>10.3f} / {statistics.median(old):<10.3f}"
                f" {statistics.median(old) / statistics.median(new):>5.1f}x   <= {goal:g} s: {verdict}; "
                f"median CPU s {cpu_new:.3f} vs {cpu_old:.3f}"
            )
        print("\nlargest imports (python -X importtime, cumulative):")
        for label, cmd in COMMANDS.items():
            print(f"  {label:<20} new: {top_imports(ROOT, cmd)}")
            print(f"  {'':<20} baseline: {top_imports(base, cmd)}")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in __import__('os').getloadavg())}")


if __name__ == "__main__":
    main()
