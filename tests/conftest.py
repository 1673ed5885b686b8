"""Fixtures shared by the app's tests."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from helpers import free_port

from smr_viz.app.app import App


@pytest.fixture(scope="module")
def app() -> Iterator[App]:
    """A running app (one robot per tab, parallel parking, cheap lighting) on a free port of 127.0.0.1."""
    a = App("127.0.0.1", free_port(), "parallel-parking", cheap_lighting=True)
    a.start()
    yield a
    a.stop()
