"""Heat maps of sweep results: the cells, the reductions over the other axes, the checks of a file, the marker."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from smr_viz.designsweep.heatmap import (
    MAX_CATEGORIES,
    HeatmapError,
    heat_map,
    load_result,
    mark,
    render_png,
    render_rgb,
)

pytest.importorskip("matplotlib")

NAN = math.nan


def write_result(path, columns: dict, axes: list[str], metrics: list[str], meta: dict | None = None) -> None:
    n = len(next(iter(columns.values())))
    table = pa.table({"index": np.arange(n), **columns, "status": ["ok"] * n})
    doc = {"axes": axes, "metrics": metrics, "spec": {"scenario": {"name": "made"}}} if meta is None else meta
    pq.write_table(table.replace_schema_metadata({b"smr_viz.sweep": json.dumps(doc).encode()}), path)


@pytest.fixture
def small(tmp_path):
    """Axes a (3 values) x b (2 values) x c (2 values: the axis reduced over); settling with some runs unsettled."""
    a, b, c = np.meshgrid([1.0, 2.0, 4.0], [10.0, 20.0], [0.0, 1.0], indexing="ij")
    settling = (a + b / 10 + c).ravel()
    settling[[0, 5]] = NAN  # (a=1, b=10, c=0) and (a=2, b=10, c=1) never settled
    path = tmp_path / "r.parquet"
    write_result(
        path,
        {
            "a": a.ravel(),
            "b": b.ravel(),
            "c": c.ravel(),
            "settling_time": pa.array(settling, mask=np.isnan(settling)),
            "peak_theta": (a * b).ravel(),
        },
        ["a", "b", "c"],
        ["settling_time", "peak_theta"],
    )
    return load_result(path)


def test_the_cells_and_the_reductions(small):
    hm = heat_map(small, "a", "b", "settling_time")
    assert hm.x.labels == ["1", "2", "4"] and hm.y.labels == ["10", "20"] and hm.reduce == "max"
    assert hm.counts.tolist() == [[2, 2, 2], [2, 2, 2]]
    # max: the worst case; a run that never settled is worse than any
    np.testing.assert_array_equal(hm.values, [[NAN, NAN, 6.0], [4.0, 5.0, 7.0]])
    np.testing.assert_array_equal(
        heat_map(small, "a", "b", "settl", reduce="min").values, [[3.0, 3.0, 5.0], [3.0, 4.0, 6.0]]
    )
    np.testing.assert_array_equal(heat_map(small, "a", "b", "settling_time", reduce="mean").values,
                                  [[3.0, 3.0, 5.5], [3.5, 4.5, 6.5]])  # fmt: skip
    assert heat_map(small, "a", "b", "settling_time").missing.tolist() == [[1, 1, 0], [0, 0, 0]]
    reached = heat_map(small, "a", "b", "reached")
    assert reached.reduce == "mean"
    np.testing.assert_array_equal(reached.values, [[0.5, 0.5, 1.0], [1.0, 1.0, 1.0]])
    np.testing.assert_array_equal(heat_map(small, "b", "a", "peak_theta").values, [[10, 20], [20, 40], [40, 80]])


def test_where_keeps_the_nearest_value_of_an_axis(small):
    hm = heat_map(small, "a", "b", "settling_time", where={"c": 0.9})
    assert hm.where == {"c": 1.0} and hm.counts.max() == 1
    np.testing.assert_array_equal(hm.values, [[3.0, NAN, 6.0], [4.0, 5.0, 7.0]])
    assert "at c = 1" in hm.title


def test_an_axis_with_many_values_is_binned(tmp_path):
    rng = np.random.default_rng(3)
    x = rng.uniform(-1.0, 1.0, 500)
    y = np.repeat([1.0, 2.0], 250)
    path = tmp_path / "r.parquet"
    write_result(path, {"x": x, "y": y, "peak_theta": np.abs(x)}, ["x", "y"], ["peak_theta"])
    hm = heat_map(load_result(path), "x", "y", "peak_theta", reduce="mean", bins=10)
    assert hm.x.binned and len(hm.x.labels) == 10 and not hm.y.binned and hm.counts.sum() == 500
    assert np.all(np.diff(hm.values[0][:5]) < 0) and np.all(np.diff(hm.values[0][5:]) > 0)  # |x| dips at 0
    assert len(np.unique(x)) > MAX_CATEGORIES


def test_choice_axes_and_an_unbounded_u_max_are_cells(tmp_path):
    path = tmp_path / "r.parquet"
    write_result(
        path,
        {
            "saturation": ["clip", "aware", "clip", "aware"],
            "u_max": pa.array([5.0, 5.0, None, None], pa.float64()),
            "peak_u1": [5.0, 4.0, 9.0, 8.0],
        },
        ["saturation", "u_max"],
        ["peak_u1"],
    )
    hm = heat_map(load_result(path), "saturation", "u_max", "peak_u1")
    assert hm.x.labels == ["aware", "clip"] and hm.y.labels == ["5", "none"]
    np.testing.assert_array_equal(hm.values, [[4.0, 5.0], [8.0, 9.0]])
    # the app marks a robot's choices and an unbounded u_max on their cells; a label the axis lacks has no place
    assert hm.x.position("clip") == 1.0 and hm.y.position("none") == 1.0 and math.isnan(hm.x.position("lqr"))
    assert math.isnan(hm.x.position(5.0)) and hm.y.position(5.0) == 0.0


def test_positions_of_values_between_and_beyond_the_cells(small):
    hm = heat_map(small, "a", "b", "peak_theta")
    assert hm.x.position(2.0) == 1.0 and hm.x.position(3.0) == 1.5 and hm.x.position(6.0) == 3.0
    assert hm.y.position(15.0) == 0.5 and math.isnan(hm.x.position(NAN))


def test_the_picture_and_the_marker(small, tmp_path):
    hm = heat_map(small, "a", "b", "peak_theta")
    png = tmp_path / "m.png"
    render_png(hm, png)
    from PIL import Image

    with Image.open(png) as im:
        assert im.size == (704, 528)  # 6.4 x 4.8 in at 110 dpi
    rgb, pixels = render_rgb(hm)
    assert rgb.shape == (pixels.height, pixels.width, 3) and rgb.dtype == np.uint8
    marked, inside = mark(rgb, pixels, hm, 2.0, 20.0)  # the centre of cell (1, 1)
    assert inside
    changed = np.argwhere(np.any(marked != rgb, axis=2))
    cx, cy = pixels.pixel(1.0, 1.0)
    assert changed.size and np.all(np.hypot(changed[:, 1] - cx, changed[:, 0] - cy) <= 12.1)
    assert (pixels.pixel(2.0, 0.0)[0] > cx) and (pixels.pixel(1.0, 0.0)[1] > cy)  # right is +x, up is +y
    _, inside = mark(rgb, pixels, hm, 100.0, 20.0)
    assert not inside


@pytest.mark.parametrize(
    ("meta", "columns", "needle"),
    [
        ({"axes": ["a"]}, {"a": [1.0]}, "does not name its axes and metrics"),
        (
            {"axes": ["a"], "metrics": ["peak_theta"]},
            {"a": [1.0]},
            "the column 'peak_theta' its metadata names is missing",
        ),
        ({"axes": ["a"], "metrics": ["peak_theta"]}, {"a": [1.0], "peak_theta": ["x"]}, "is string, not double"),
        ({"axes": [1], "metrics": []}, {"a": [1.0]}, "does not name its axes"),
    ],
)
def test_a_file_that_is_not_a_whole_sweep_result_is_refused(tmp_path, meta, columns, needle):
    path = tmp_path / "r.parquet"
    write_result(path, columns, [], [], meta=meta)
    with pytest.raises(HeatmapError, match=None) as e:
        load_result(path)
    assert needle in str(e.value)


def test_a_result_too_large_is_refused_before_it_is_read(small, tmp_path):
    path = tmp_path / "big.parquet"
    write_result(path, {"a": np.arange(50.0), "peak_theta": np.arange(50.0)}, ["a"], ["peak_theta"])
    with pytest.raises(HeatmapError, match="has 50 rows; a map reads at most 10"):
        load_result(path, max_rows=10)


@pytest.mark.parametrize(
    ("reduce", "says"), [("max", "a run of the cell did not settle"), ("mean", "no run of the cell settled")]
)
def test_the_note_on_grey_cells_says_what_they_are_and_clears_the_x_label(small, reduce, says):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    from smr_viz.designsweep.heatmap import _figure

    for size in ((4.6, 3.8), (6.4, 4.8)):  # the app's picture and sweep-plot's
        fig, ax = _figure(heat_map(small, "a", "b", "settling", reduce=reduce), size, 100)
        FigureCanvasAgg(fig).draw()
        (note,) = [t for t in fig.findobj(Text) if t.get_text().startswith("grey")]
        assert says in note.get_text()
        label = ax.xaxis.label.get_window_extent()
        assert not note.get_window_extent().overlaps(label)
        assert note.get_window_extent().y1 <= label.y0  # below it
