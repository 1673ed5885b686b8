"""The stated limits on steps and memory: refused at once, with the limit, the amount and what to change."""

import numpy as np
import pytest

from smr_viz.analysis import roa_map, table2
from smr_viz.limits import (
    MAX_BATCH_STEPS,
    MAX_STEPS,
    MAX_TRACE_ROWS,
    TRACE_ROW_BYTES,
    check_batch,
    check_run,
    check_work,
)
from smr_viz.params import SimConfig
from smr_viz.scenarios import load_scenario
from smr_viz.simulator import Simulator, simulate
from smr_viz.trace import TRACE_FIELDS


def test_a_run_within_the_limits_counts_its_steps():
    assert check_run(40.0, 1e-3) == 40_000
    assert check_run(40.0, 1e-3, 10) == 40_000
    assert check_run(MAX_STEPS * 1e-3, 1e-3, 10) == MAX_STEPS


@pytest.mark.parametrize(
    ("duration", "dt", "needle"),
    [
        (1e6, 1e-3, "duration 1e+06 s at dt 0.001 s is 1e+09 integration steps; a run is limited to 2e+07 steps"),
        (40.0, 1e-9, "is 4e+10 integration steps"),
        (1e300, 1e-6, "is 1e+306 integration steps"),
        (1.0, 5e-324, "is inf integration steps"),
    ],
)
def test_too_many_steps_are_refused_naming_the_limit_and_what_to_change(duration, dt, needle):
    with pytest.raises(ValueError) as e:
        check_run(duration, dt)
    assert needle in str(e.value)
    assert "shorten the duration or enlarge dt" in str(e.value)


def test_the_names_of_the_quantities_can_be_the_flags():
    with pytest.raises(ValueError, match=r"^--duration 1e\+06 s at --dt 0.001 s is 1e\+09"):
        check_run(1e6, 1e-3, duration_name="--duration", dt_name="--dt")


def test_a_trace_row_has_the_size_of_the_trace_fields():
    assert 8 * len(TRACE_FIELDS) == TRACE_ROW_BYTES


def test_a_trace_beyond_the_memory_limit_is_refused_before_it_is_allocated():
    # 2e4 s at 1 ms is within the step limit, but sampled every step it is 2e7 rows (2.2 GiB)
    with pytest.raises(ValueError) as e:
        check_run(2e4, 1e-3, 1, sample_name="--sample-dt")
    msg = str(e.value)
    assert "2e+07 samples (2.72 GB)" in msg and f"limited to {MAX_TRACE_ROWS:.0e} samples (272 MB)" in msg
    assert "enlarge --sample-dt" in msg
    assert check_run(2e4, 1e-3, 10) == 2e7  # every 10 ms it fits
    with pytest.raises(ValueError, match="capacity = 1e\\+08 rows would take 13.6 GB"):
        check_run(1.0, 1e-3, 1, capacity=100_000_000)


@pytest.mark.parametrize("record_every", [0, -1, 2.5, True, 10**30])
def test_record_every_must_be_a_whole_number_of_steps_within_a_run(record_every):
    with pytest.raises(ValueError, match="record_every"):
        check_run(1.0, 1e-3, record_every)


def test_a_batch_is_limited_in_robots_times_steps():
    assert check_batch(775, 5.0, 1e-3) == 5000
    with pytest.raises(ValueError) as e:
        check_batch(1001 * 1001, 5.0, 1e-3)
    assert "1002001 robots x 5000 steps" in str(e.value) and f"{MAX_BATCH_STEPS:.0e} robot-steps" in str(e.value)


def test_an_analysis_is_limited_in_its_steps_in_all():
    check_work(MAX_STEPS, "x", "y")
    with pytest.raises(ValueError, match="a sweep is 3e\\+07 integration steps in all.*: give fewer bounds"):
        check_work(3e7, "a sweep", "give fewer bounds")


def test_the_simulator_refuses_a_run_beyond_the_limits_before_allocating_its_history():
    # used to try to allocate 112 GiB (duration 1e6 s sampled every 1 ms) or to run 1e9 steps
    with pytest.raises(ValueError, match="is 1e\\+09 integration steps"):
        Simulator(config=SimConfig(duration=1e6))
    with pytest.raises(ValueError, match="1e\\+07 samples"):
        Simulator(config=SimConfig(duration=1e4), record_every=1)
    with pytest.raises(ValueError, match="is 4e\\+07 integration steps"):
        simulate(config=SimConfig(dt=1e-6))
    with pytest.raises(ValueError, match="record_every"):
        Simulator(record_every=10**30)


def test_a_scenario_with_a_long_duration_is_refused_when_it_is_run():
    sc = load_scenario("attitude")
    long = sc.replace(config=sc.config.replace(duration=1e6))
    with pytest.raises(ValueError, match="a run is limited to 2e\\+07 steps"):
        long.simulator()


def test_roa_refuses_a_batch_beyond_the_limit():
    with pytest.raises(ValueError, match="robot-steps; a batch is limited"):
        roa_map(np.linspace(-1, 1, 1001), np.linspace(-1, 1, 1001))
    with pytest.raises(ValueError, match="is 1e\\+12 integration steps"):
        roa_map([0.1], [0.0], duration=1e6, config=SimConfig(controller="balance", dt=1e-6))
    with pytest.raises(ValueError, match="duration = 1000000000.0 is not allowed"):
        roa_map([0.1], [0.0], duration=1e9)


def test_table2_refuses_more_rows_than_its_budget_before_computing_any():
    with pytest.raises(ValueError, match="a Table 2 of 2000 rows is 4.1e\\+08 integration steps.*at most 97 rows"):
        table2([0.1] * 2000)
