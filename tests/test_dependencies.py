"""The hooks into viser's and numba's internals are in place (pyproject bounds those versions; these tests say
when a release breaks them): a fallback would keep the app working, slower or unguarded, without a word."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import viser
from helpers import free_port, wait_for

from smr_viz.app.senders import markdown_sender, pose_sender, prop_sender


@pytest.fixture(scope="module")
def server() -> Iterator[viser.ViserServer]:
    s = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    yield s
    s.stop()


def _refuse_public(monkeypatch: pytest.MonkeyPatch, cls: type, prop: str) -> None:
    """Make the public setter of ``prop`` raise: a sender that falls back to it fails the test."""
    getter = getattr(cls, prop).fget

    def setter(self: Any, value: Any) -> None:
        raise AssertionError(f"the public setter {cls.__name__}.{prop} was used")

    monkeypatch.setattr(cls, prop, property(getter, setter))


def test_the_pose_sender_queues_the_message_itself(server: viser.ViserServer, monkeypatch: pytest.MonkeyPatch) -> None:
    frame = server.scene.add_frame("/pose-test", show_axes=False)
    send_position = pose_sender(frame, "position")
    send_wxyz = pose_sender(frame, "wxyz")
    assert send_position.__qualname__ == send_wxyz.__qualname__ == "pose_sender.<locals>.send"
    _refuse_public(monkeypatch, type(frame), "position")
    _refuse_public(monkeypatch, type(frame), "wxyz")
    send_position((1.0, 2.0, 3.0))
    send_wxyz((0.0, 1.0, 0.0, 0.0))
    np.testing.assert_array_equal(frame._impl.position, [1.0, 2.0, 3.0])  # the stored value follows
    np.testing.assert_array_equal(frame._impl.wxyz, [0.0, 1.0, 0.0, 0.0])


def test_the_prop_sender_queues_the_update_itself(server: viser.ViserServer, monkeypatch: pytest.MonkeyPatch) -> None:
    empty = np.zeros(1)
    plot = server.gui.add_uplot((empty, empty), ({"label": "t"}, {"label": "y"}))
    segments = server.scene.add_line_segments(
        "/segments-test", np.zeros((4, 2, 3), dtype=np.float32), np.zeros((4, 2, 3), dtype=np.uint8)
    )
    send_data, send_points = prop_sender(plot, "data"), prop_sender(segments, "points")
    assert send_data.__qualname__ == send_points.__qualname__ == "prop_sender.<locals>.send"
    calls: list[str] = []
    for cls in (type(plot), type(segments)):
        original = cls.__setattr__

        def spy(self: Any, name: str, value: Any, _original: Any = original) -> None:
            calls.append(name)  # the generic prop setter (with its casts and comparisons)
            _original(self, name, value)

        monkeypatch.setattr(cls, "__setattr__", spy)
    data = (np.arange(3.0), np.arange(3.0) * 2)
    send_data(data)
    points = np.ones((4, 2, 3), dtype=np.float32)
    send_points(points)
    assert calls == []
    assert plot._impl.props.data is data and segments._impl.props.points is points


def test_the_markdown_sender_sets_the_text_itself(server: viser.ViserServer, monkeypatch: pytest.MonkeyPatch) -> None:
    md = server.gui.add_markdown("start")
    send = markdown_sender(md)
    assert send.__qualname__ == "markdown_sender.<locals>.fast"
    _refuse_public(monkeypatch, type(md), "content")
    send("**t = 1.00 s**")
    assert md._impl.props._markdown == "**t = 1.00 s**" and md.content == "**t = 1.00 s**"


def test_the_app_draws_through_the_fast_senders() -> None:
    """What the app's own scene, plots and status lines hold for a real session are the fast senders."""
    from smr_viz.app.app import App

    app = App("127.0.0.1", free_port(), "parallel-parking", cheap_lighting=True, shared=True)
    app.start()
    try:
        session = app.shared_session
        assert session is not None
        wait_for(lambda: session.count > 12, what="a few frames")
        senders = [*session.scene._send.values(), *session.panel.plots._send.values()]
        senders += session.panel._md_send.values()
        names = {fn.__qualname__ for fn in senders}
        assert names == {"pose_sender.<locals>.send", "prop_sender.<locals>.send", "markdown_sender.<locals>.fast"}
    finally:
        app.stop()


def test_numbas_cache_carries_the_package_stamp() -> None:
    """smr_viz's jit module puts its own cache locators in front of numba's, so every cached kernel is stamped with a
    hash of every core source file (an edit of kernels/bounded.py must invalidate the controller's cache)."""
    import importlib
    import sys

    from numba.core import caching

    import smr_viz.analysis
    import smr_viz.arrays
    import smr_viz.simulator

    dispatchers = {
        id(obj): obj
        for name, module in list(sys.modules.items())
        if name.startswith("smr_viz")
        for obj in vars(module).values()
        if hasattr(obj, "py_func") and hasattr(obj, "_cache")
    }
    assert len(dispatchers) > 20
    modules = {type(d._cache._impl._locator).__module__ for d in dispatchers.values()}
    (module,) = modules  # one locator family for all of them: the stamped one
    assert module.startswith("smr_viz.") and module.rsplit(".", 1)[-1] == "_jit", module
    jit = importlib.import_module(module)
    assert [cls.__module__ for cls in caching.CacheImpl._locator_classes[:3]] == [module] * 3
    stamp = jit._package_stamp()
    for d in dispatchers.values():
        source_stamp = d._cache._impl._locator.get_source_stamp()
        assert isinstance(source_stamp, tuple) and source_stamp[1] == stamp, d.py_func.__qualname__
    assert smr_viz.arrays.COMPILED.argmin_argmax.py_func.__qualname__ in {
        d.py_func.__qualname__ for d in dispatchers.values()
    }


def test_every_dependency_is_bounded_to_the_releases_the_suite_runs_on() -> None:
    """Each requirement of the package and of its extras (the test extra installs the others) has a lower and an upper bound, and what is installed
    (what this suite runs on) lies between them."""
    import tomllib
    from importlib.metadata import version
    from pathlib import Path

    from packaging.requirements import Requirement

    project = tomllib.loads((Path(__file__).resolve().parent.parent / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    requirements = [
        Requirement(r) for r in [*project["dependencies"], *(r for extra in extras.values() for r in extra)]
    ]
    names = {r.name for r in requirements}
    assert {"viser", "numba", "numpy", "scipy", "trimesh", "websockets", "orjson", "tqdm", "pyarrow"} <= names
    for req in requirements:
        operators = {spec.operator for spec in req.specifier}
        assert ">=" in operators and "<" in operators, f"{req}: needs a lower and an upper bound"
        installed = version(req.name)
        assert req.specifier.contains(installed, prereleases=True), f"{req.name} {installed} is outside {req}"


_CACHE_WHERE = r"""
import json, sys
from smr_viz.kernels import _jit, trig
trig.atan(0.5)  # compiled (or loaded) and cached
print(json.dumps({"dir": _jit.kernel_cache_dir(), "path": trig.atan._cache._impl._locator.get_cache_path()}))
"""


@pytest.mark.parametrize("numba_dir", [False, True])
def test_the_kernel_cache_is_per_machine_in_the_users_cache_directory(tmp_path: Path, numba_dir: bool) -> None:
    """The compiled kernels are cached in the user's cache directory (XDG_CACHE_HOME/smr-viz/<stamp>), or under
    NUMBA_CACHE_DIR when the user set it, never in the source tree (numba's default is __pycache__ beside the source)."""
    import json
    import os
    import subprocess
    import sys

    from helpers import ROOT

    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    if numba_dir:
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba")
    out = subprocess.run([sys.executable, "-c", _CACHE_WHERE], capture_output=True, text=True, env=env, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    where = json.loads(out.stdout.strip().splitlines()[-1])
    base = tmp_path / ("numba" if numba_dir else "xdg/smr-viz")
    assert Path(where["dir"]).parent == base and len(Path(where["dir"]).name.split("-")[-1]) == 16
    assert Path(where["path"]).is_relative_to(base)
    assert list(Path(where["path"]).glob("trig.atan-*.nbi")), sorted(Path(where["path"]).iterdir())
    assert not Path(where["path"]).is_relative_to(ROOT)
