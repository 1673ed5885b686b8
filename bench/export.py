"""Trace export: ``simulate switching --duration 200 --sample-dt 0.001 --out run.{csv,json,parquet}``, this tree against
the baseline's, time and peak memory.

    python bench/export.py [--repeats 3] [--duration 200] [--baseline REV]

Two measurements per format, each in a fresh process from this tree and from a git worktree of the baseline commit
(default: main before the fast-start work), alternately:

  write    the run's trace (200,001 rows of 17 columns) made once, then ``Trace.write`` alone: wall time and the peak
           of Python's allocations during the write (tracemalloc: what the writer holds beside the trace);
  command  the whole ``python -m smr_viz simulate ... --out FILE``: wall time and the process's peak resident memory
           (/usr/bin/time -v's "Maximum resident set size").

The baseline has no Parquet writer (its row is '-'). Exit status 0 always.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import BASE_COMMIT, ROOT, baseline_tree, describe, machine_header, tree_env

WRITE = r"""
import json, sys, time, tracemalloc
from smr_viz.scenarios import load_scenario
sc = load_scenario("switching")
duration, path = float(sys.argv[1]), sys.argv[2]
sim = sc.replace(config=sc.config.replace(duration=duration)).simulator(record_every=1)
sim.run_until(duration)
tr = sim.trace()
meta = {"scenario": sc.to_dict(), "status": sim.status}
tracemalloc.start()
t0 = time.perf_counter()
tr.write(path, meta)
wall = time.perf_counter() - t0
peak = tracemalloc.get_traced_memory()[1]
print(json.dumps({"wall": wall, "peak": peak, "rows": len(tr)}))
"""


def write_once(tree: Path, duration: float, path: Path) -> dict[str, float]:
    out = subprocess.run(
        [sys.executable, "-c", WRITE, str(duration), str(path)], cwd=tree, env=tree_env(tree), capture_output=True,
        text=True,
    )  # fmt: skip
    if out.returncode != 0:
        raise RuntimeError(out.stderr.strip().splitlines()[-1])
    return json.loads(out.stdout.strip().splitlines()[-1])


def command_once(tree: Path, duration: float, path: Path) -> tuple[float, float]:
    """(wall s, max RSS MB) of the whole command."""
    t0 = time.perf_counter()
    out = subprocess.run(
        ["/usr/bin/time", "-v", sys.executable, "-m", "smr_viz", "simulate", "switching", "--duration", str(duration),
         "--sample-dt", "0.001", "--out", str(path)],
        cwd=tree, env=tree_env(tree), capture_output=True, text=True,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", out.stderr)
    return wall, (int(m.group(1)) / 1024 if m else float("nan"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", type=float, default=200.0)
    ap.add_argument("--baseline", default=BASE_COMMIT)
    args = ap.parse_args()
    print(machine_header(f"export: simulate switching --duration {args.duration:g} --sample-dt 0.001 --out FILE"))
    with baseline_tree(args.baseline) as base, tempfile.TemporaryDirectory() as tmp:
        trees = {"new": ROOT, "baseline": base}
        print(f"new: {describe(ROOT)}; baseline: {describe(base)}")
        for tree in trees.values():  # numba's cache (the baseline compiles here)
            write_once(tree, 0.1, Path(tmp) / "warm.csv")
        print(
            f"\n{'format':<8} {'':<9} {'write s':>8} {'write peak MB':>14} {'command s':>10} {'max RSS MB':>11}  (best of {args.repeats})"
        )
        for suffix in (".csv", ".json", ".parquet"):
            best: dict[str, list[float]] = {}
            for _ in range(args.repeats):
                for name, tree in trees.items():
                    if name == "baseline" and suffix == ".parquet":
                        continue
                    path = Path(tmp) / f"{name}{suffix}"
                    w = write_once(tree, args.duration, path)
                    c = command_once(tree, args.duration, path)
                    row = [w["wall"], w["peak"] / 1e6, c[0], c[1]]
                    best[name] = [min(a, b) for a, b in zip(best.get(name, row), row, strict=True)]
            for name in trees:
                r = best.get(name)
                cells = "-" if r is None else f"{r[0]:>8.2f} {r[1]:>14.1f} {r[2]:>10.2f} {r[3]:>11.0f}"
                print(f"{suffix:<8} {name:<9} {cells}")
            if "baseline" in best:
                n, o = best["new"], best["baseline"]
                print(
                    f"{suffix:<8} {'ratio':<9} {o[0] / n[0]:>7.1f}x {o[1] / n[1]:>13.1f}x {o[2] / n[2]:>9.1f}x {o[3] / n[3]:>10.1f}x"
                )
        size = {s: (Path(tmp) / f"new{s}").stat().st_size / 1e6 for s in (".csv", ".json", ".parquet")}
        print("file sizes (new): " + ", ".join(f"{s} {mb:.1f} MB" for s, mb in size.items()))
    print(f"load average after: {' '.join(f'{v:.2f}' for v in __import__('os').getloadavg())}")


if __name__ == "__main__":
    main()
