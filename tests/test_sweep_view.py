"""The sweep map beside the live robot (smr_viz.app.sweep_view): the map of a result the server was started with,
the robot's values marked on it and followed as they change, a client choosing only among the offered names,
and server.py refusing a --sweep it cannot offer in one line."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from helpers import connect, free_port, load_server_module, wait_for
from sweep_specs import GRID, write
from test_cli_contract import check_contract

from smr_viz.app import sweep_view
from smr_viz.app.app import App
from smr_viz.app.sweep_view import SweepView, value_in_force
from smr_viz.designsweep.heatmap import load_result
from smr_viz.model import Posture, State
from smr_viz.params import Gains, RobotParams, SimConfig

pytest.importorskip("matplotlib")
pytestmark = pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning")


@pytest.fixture(scope="module")
def result_path(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("sweep-view")
    rc, _, _ = check_contract(["sweep", str(write(d, "g.toml", GRID)), "--quiet"])
    assert rc == 0
    return d / "g.parquet"


def flush() -> None:
    """Wait until the map's worker has drawn what was asked of it so far."""
    sweep_view._WORKER.submit(lambda: None).result(timeout=60)


class Frame:
    def __init__(self, sigma: float = -0.2, kappa: float = 5.0) -> None:
        self.gains = Gains(sigma=sigma, kappa=kappa)
        self.next_robot = RobotParams(m_b=12.0)
        self.config = SimConfig(u_max=None)
        self.next_initial = State(theta=0.1)
        self.goal = Posture(x=1.0)


def test_the_values_in_force_by_their_set_names():
    f = Frame(-0.3, 4.0)
    assert value_in_force(f, "sigma") == -0.3 and value_in_force(f, "kappa") == 4.0
    assert value_in_force(f, "m_b") == 12.0 and value_in_force(f, "initial.theta") == 0.1
    assert value_in_force(f, "goal.x") == 1.0 and value_in_force(f, "u_max") == "none"
    assert value_in_force(f, "controller") == "full" and value_in_force(f, "zeta") is None


def test_the_map_marks_the_robots_values_and_follows_them(result_path):
    from app_fakes import FakeGui

    view = SweepView(FakeGui(), {"g.parquet": load_result(result_path)})
    assert view.gui_result.value == "g.parquet" and (view.gui_x.value, view.gui_y.value) == ("sigma", "kappa")
    assert view.gui_metric.value == "settling_time" and "reached" in view.gui_metric.options
    flush()
    plain = view.gui_image.image
    assert isinstance(plain, np.ndarray) and plain.ndim == 3
    view.show(Frame(-0.3, 3.0))  # between the grid's sigma values -0.3667 and -0.2333, at kappa = 3
    flush()
    first = view.gui_image.image
    assert "ring: this robot, sigma = -0.3, kappa = 3" in view.gui_caption.content
    _, hm, base, pixels = view._base  # type: ignore[misc]
    changed = np.argwhere(np.any(first != base, axis=2))
    cx, cy = pixels.pixel(hm.x.position(-0.3), hm.y.position(3.0))
    assert changed.size and np.all(np.hypot(changed[:, 1] - cx, changed[:, 0] - cy) <= 12.1)
    view.show(Frame(-0.3, 3.0))  # the same values: nothing to draw
    flush()
    assert view.gui_image.image is first
    view.show(Frame(-0.1, 6.0))
    flush()
    moved = np.argwhere(np.any(view.gui_image.image != base, axis=2))
    assert moved[:, 1].mean() > changed[:, 1].mean() and moved[:, 0].mean() < changed[:, 0].mean()  # right and up
    view.show(Frame(-2.0, 6.0))
    flush()
    assert "is beyond the map (red square)" in view.gui_caption.content


def test_a_choice_the_axis_does_not_have_is_said_not_marked(tmp_path):
    from app_fakes import FakeGui

    spec = write(tmp_path, "c.toml", 'scenario = "parallel-parking"\nset = { duration = 0.2 }\n\n[axes]\n'
                 'sigma = { values = [-0.3, -0.2] }\nbalance = { values = ["lqr"] }\n')  # fmt: skip
    assert check_contract(["sweep", str(spec), "--quiet"])[0] == 0
    view = SweepView(FakeGui(), {"c": load_result(tmp_path / "c.parquet")})
    assert (view.gui_x.value, view.gui_y.value) == ("sigma", "balance")
    flush()
    plain = view.gui_image.image
    view.show(Frame())  # balance = cl: not on the map
    flush()
    assert "this robot's balance = cl is not a value of this map's axis" in view.gui_caption.content
    assert np.array_equal(view.gui_image.image, plain)


def test_without_results_the_tab_says_how_to_load_one():
    from app_fakes import FakeGui

    view = SweepView(FakeGui(), {})
    assert view.gui_result.value == "(none)" and "server.py --sweep RESULT.parquet" in view.gui_intro.content
    view.show(Frame())  # nothing to mark: no work for the worker
    assert view._base is None and view._want == {}


# ---- a live server ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def app(result_path) -> Iterator[App]:
    a = App(
        "127.0.0.1",
        free_port(),
        "parallel-parking",
        cheap_lighting=True,
        sweeps={"g.parquet": load_result(result_path)},
    )
    a.start()
    yield a
    a.stop()


def ring_centre(image: np.ndarray, base: np.ndarray) -> tuple[float, float]:
    """Where the marker is drawn: the mean (column, row) of the pixels that differ from the unmarked map."""
    changed = np.argwhere(np.any(image != base, axis=2))
    assert changed.size, "no marker drawn"
    return float(changed[:, 1].mean()), float(changed[:, 0].mean())


def test_a_tab_sees_the_servers_results_by_name_and_nothing_else(app):
    client, session = connect(app)
    with client:
        view = session.sweep_view
        uuid = client.uuid("sweep result")
        assert client.options[uuid] == ("g.parquet",)
        wait_for(lambda: "ring: this robot" in view.gui_caption.content, timeout=60, what="the marked map")
        for raw in ("/etc/passwd", "../g.parquet", "g.parquet\x00", 5, None):
            n = len(client.notifications)
            client.set_value(uuid, raw)
            wait_for(lambda n=n: client.notes_since(n), what=f"the refusal of {raw!r}")
            assert view.gui_result.value == "g.parquet"
        x = client.uuid("across (x)")
        client.set_value(x, "initial.theta")
        wait_for(lambda: "over initial.theta x kappa" in view.gui_caption.content, timeout=60, what="the new map")
        wait_for(lambda: "initial.theta = 0" in view.gui_caption.content, timeout=60, what="the robot marked on it")


def test_the_marker_follows_sigma_and_kappa_set_in_the_gui(app):
    client, session = connect(app)
    with client:
        view = session.sweep_view
        start = "ring: this robot, sigma = -0.2, kappa = 5"  # parallel parking's gains
        wait_for(lambda: start in view.gui_caption.content, timeout=60, what="the robot's gains marked")
        base = view._base[2]  # type: ignore[index]
        c0 = ring_centre(view.gui_image.image, base)
        client.set_value(client.uuid("sigma (CL constant)"), -0.4)
        wait_for(lambda: "sigma = -0.4, kappa = 5" in view.gui_caption.content, timeout=60, what="sigma moved")
        c1 = ring_centre(view.gui_image.image, base)
        assert c1[0] < c0[0] - 20 and abs(c1[1] - c0[1]) < 2  # left: a smaller sigma, the same kappa
        client.set_value(client.uuid("kappa (heading gain)"), 3.0)
        wait_for(lambda: "sigma = -0.4, kappa = 3" in view.gui_caption.content, timeout=60, what="kappa moved")
        c2 = ring_centre(view.gui_image.image, base)
        assert c2[1] > c1[1] + 20 and abs(c2[0] - c1[0]) < 2  # down: a smaller kappa (rows grow downwards)
        assert session.loop.sim.gains.sigma == -0.4 and session.loop.sim.gains.kappa == 3.0


@pytest.mark.parametrize(
    ("make", "says"),
    [
        (lambda d: [d / "x.parquet"], "is not a Parquet file"),
        (lambda d: [d / "missing.parquet"], "does not exist"),
        (lambda d: [d], "is a directory"),
        (lambda d: [d / "a" / "g.parquet", d / "b" / "g.parquet"], "two results are named 'g.parquet'"),
    ],
)
def test_server_py_refuses_a_sweep_it_cannot_offer_in_one_line(tmp_path, capsys, result_path, make, says):
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "g.parquet").write_bytes(result_path.read_bytes())
    (tmp_path / "x.parquet").write_text("no")
    code = load_server_module().main([arg for path in make(tmp_path) for arg in ("--sweep", str(path))])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("server.py: error: --sweep: ") and says in err


def test_server_py_says_in_one_line_that_the_map_needs_matplotlib(result_path, capsys, monkeypatch):
    monkeypatch.setattr(sweep_view, "matplotlib_missing", lambda: "the sweep map needs matplotlib: pip install x")
    code = load_server_module().main(["--sweep", str(result_path)])
    err = capsys.readouterr().err
    assert code == 2 and err == "server.py: error: --sweep: the sweep map needs matplotlib: pip install x\n"
