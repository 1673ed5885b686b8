"""The bundled scenarios' traces are bit-identical to the recorded references (tests/data/reference_traces.json).

A restructuring of the code must not change a single bit of what the simulator computes; a change of the
numbers is made on purpose and re-records the references (tests/reference_traces.py).
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
from reference_traces import OUT, cases

from smr_viz.trace import TRACE_FIELDS

REFERENCE = json.loads(OUT.read_text())
CASES = cases()


@pytest.mark.parametrize("name", sorted(REFERENCE["traces"]))
def test_trace_is_bit_identical_to_the_reference(name: str) -> None:
    ref = REFERENCE["traces"][name]
    scenario = CASES[name]
    sim = scenario.simulator(record_every=REFERENCE["record_every"])
    sim.run_until(scenario.config.duration)
    cols = [TRACE_FIELDS.index(c) for c in REFERENCE["columns"]]
    data = np.ascontiguousarray(sim.trace().data[:, cols])
    assert sim.status == ref["status"]
    assert data.shape[0] == ref["rows"]
    # the sampled rows first: a mismatch there says where and by how much
    np.testing.assert_array_equal(data[:: REFERENCE["sample_every"]], np.array(ref["sample"]))
    assert hashlib.sha256(data.tobytes()).hexdigest() == ref["sha256"]
