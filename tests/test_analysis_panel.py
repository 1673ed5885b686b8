"""The Analysis panel's jobs (smr_viz.app.analysis_panel) on stand-ins for viser and for the background thread:
the region and Table 2 wait for the compiled kernels (never compiled nor run interpreted in the server), saying so."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from typing import Any

from app_fakes import Event, FakeGui

from smr_viz.app.analysis_panel import AnalysisPanel
from smr_viz.app.background import Job
from smr_viz.kernels.backend import compiled, interpreted
from smr_viz.params import Gains, RobotParams, SimConfig


class Jobs:
    """Stands in for the background Worker: keeps what is submitted, runs nothing."""

    def __init__(self) -> None:
        self.jobs: list[Job] = []

    def submit(self, job: Job) -> bool:
        self.jobs.append(job)
        return False

    def cancel(self, owner: object) -> None:
        return None

    def kinds(self) -> list[str]:
        return [j.kind for j in self.jobs]


ROBOT, GAINS, CONFIG = RobotParams(), Gains(), SimConfig()


@dataclass
class Frame:
    backend: Any
    kernels_note: str = ""
    robot: RobotParams = ROBOT
    gains: Gains = GAINS
    config: SimConfig = CONFIG
    views: Any = None


def panel() -> tuple[AnalysisPanel, Jobs]:
    jobs = Jobs()
    p = AnalysisPanel(FakeGui(), lambda gui: None, lambda th, thd: None, worker=jobs)  # type: ignore[arg-type]
    return p, jobs


NOTE = "interpreted kernels while the compiled ones are built (the first start of this version on this machine)"


def test_the_region_and_table2_wait_for_the_compiled_kernels_and_say_so() -> None:
    p, jobs = panel()
    p.update(Frame(interpreted(), NOTE), now=0.0)
    assert jobs.kinds() == ["locus"]  # the locus is closed-form numpy: at once
    assert "preparing the region" in p.gui_roa_status.content and NOTE in p.gui_roa_status.content
    asyncio.run(p._clicked_table2(Event()))  # a student asks for Table 2 meanwhile
    assert "table2" not in jobs.kinds() and "preparing Table 2" in p.gui_table2.content
    p.update(Frame(interpreted(), NOTE), now=1.0)
    assert "roa" not in jobs.kinds()
    p.update(Frame(compiled()), now=2.0)  # the robot switched: the compiled kernels are in
    assert jobs.kinds() == ["locus", "roa", "table2"]


def test_when_the_compiled_kernels_cannot_be_built_the_region_says_where_to_compute_it() -> None:
    p, jobs = panel()
    failed = "interpreted kernels (slower): the compiled ones could not be built (RuntimeError: no compiler)"
    p.update(Frame(interpreted(), failed), now=0.0)
    assert "roa" not in jobs.kinds()
    assert "could not be built" in p.gui_roa_status.content and "command line" in p.gui_roa_status.content


def test_on_the_compiled_kernels_the_region_and_table2_start_at_once() -> None:
    p, jobs = panel()
    p.update(Frame(compiled()), now=0.0)
    assert jobs.kinds() == ["locus", "roa"]
    asyncio.run(p._clicked_table2(Event()))
    assert jobs.kinds() == ["locus", "roa", "table2"]
