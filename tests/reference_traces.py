"""Record the reference traces that tests/test_reference_traces.py compares against.

    python tests/reference_traces.py

For every bundled scenario (and the switching case at 5 N m with the saturation-aware layer) it runs the
scenario's whole duration at its own dt, one row every 10 steps, and stores the SHA-256 of the trace's
float64 bytes, the row count and every 250th row. The wheel-torque columns tau1 and tau2 are left out: they
are derived from u1 and u2 and were redefined on purpose (trust issue, item 3). Re-record only when a change
of the numbers is intended, and say why in the commit.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from smr_viz.scenarios import Scenario, bundled_scenarios, load_scenario
from smr_viz.trace import TRACE_FIELDS

HERE = Path(__file__).resolve().parent / "data"
OUT = HERE / "reference_traces.json"
COLUMNS = tuple(n for n in TRACE_FIELDS if n not in ("tau1", "tau2"))
SAMPLE_EVERY = 250


def cases() -> dict[str, Scenario]:
    out = {name: load_scenario(name) for name in bundled_scenarios()}
    sat = load_scenario("switching-saturated")
    out["switching-saturated/aware"] = sat.replace(config=sat.config.replace(saturation="aware"))
    return out


def record(scenario: Scenario) -> dict[str, object]:
    sim = scenario.simulator(record_every=10)
    sim.run_until(scenario.config.duration)
    data = np.ascontiguousarray(sim.trace().data[:, [TRACE_FIELDS.index(c) for c in COLUMNS]])
    return {
        "status": sim.status,
        "rows": int(data.shape[0]),
        "sha256": hashlib.sha256(data.tobytes()).hexdigest(),
        "sample": [[float(v) for v in row] for row in data[::SAMPLE_EVERY]],
    }


def main() -> None:
    doc = {"columns": list(COLUMNS), "sample_every": SAMPLE_EVERY, "record_every": 10}
    doc["traces"] = {name: record(sc) for name, sc in cases().items()}
    OUT.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
