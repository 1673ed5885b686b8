"""Fast paths for the per-frame updates the app sends through viser (poses 60 Hz, plots and trail 10 Hz).

viser's public setters (``handle.position = ...``, ``plot.data = ...``, ``segments.points = ...``)
first cast and compare the value: the pose setter with ``np.allclose`` (~20 us a call), the
generic prop setter by building ``npt.NDArray[np.float16]``, ``[np.float32]`` and
``[np.float64]`` type aliases for every array it is given (``typing`` subscription, ~10 us an
array) and then ``np.array_equal``. With 30 clients that was a quarter (poses) and a fifth (plots,
trail) of the server's time under the GIL. The senders here queue the same messages through the
same viser queues and keep the handle's stored value in step; the caller has already decided that
the value changed and gives it in the dtype viser stores (float64 for uPlot data, float32 for
scene arrays). With a viser that lacks these internals they fall back to the public setters (and
tests/test_dependencies.py fails: pyproject bounds viser to the releases it ran on).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["pose_sender", "prop_sender", "markdown_sender"]


def pose_sender(handle: Any, field: str) -> Callable[[tuple[float, ...]], None]:
    """A function that sends a new ``position`` or ``wxyz`` of a scene node.

    It sends what the public setter would (viser 1.x's ``SetPositionMessage`` /
    ``SetOrientationMessage`` through ``_queue_scene_message``, which stamps the node's owner scope)
    without the setter's ``np.allclose`` against the current value.
    """
    try:
        from viser import _messages as vm

        impl = handle._impl
        queue = impl.api._queue_scene_message
        current = getattr(impl, field)
        make: Any = vm.SetPositionMessage if field == "position" else vm.SetOrientationMessage
        assert isinstance(current, np.ndarray) and isinstance(impl.name, str)
    except (ImportError, AttributeError, AssertionError):  # pragma: no cover - another viser

        def public(value: tuple[float, ...]) -> None:
            setattr(handle, field, value)

        return public

    def send(value: tuple[float, ...]) -> None:
        if impl.removed:
            raise RuntimeError(f"cannot move the removed scene node {impl.name!r}")
        getattr(impl, field)[:] = value  # read each time: viser may rebind it (transform controls do)
        queue(make(impl.name, value))

    return send


def prop_sender(handle: Any, name: str) -> Callable[[Any], None]:
    """A function that assigns the prop ``name`` of a GUI element or scene node and sends it.

    What viser's generic setter does after its cast and equality check: store the value in the
    handle's props and queue the handle's update message (``GuiUpdateMessage`` for a GUI element,
    ``SceneNodeUpdateMessage`` stamped with the owner scope for a scene node). The value is stored
    and sent as given, so the caller must not mutate it afterwards (the app builds fresh arrays).
    """
    try:
        impl = handle._impl
        props = impl.props
        queue = handle._queue_update
        getattr(props, name)
        assert callable(queue) and isinstance(impl.removed, bool)
    except (AttributeError, AssertionError):  # pragma: no cover - another viser

        def public(value: Any) -> None:
            setattr(handle, name, value)

        return public

    def send(value: Any) -> None:
        if impl.removed:
            raise RuntimeError(f"cannot assign {name!r} of a removed {type(handle).__name__}")
        setattr(props, name, value)
        queue(name, value)

    return send


def markdown_sender(handle: Any) -> Callable[[str], None]:
    """A function that sets the content of a markdown GUI element (the status lines, at 10 Hz).

    viser's ``content`` setter keeps the text, rewrites image links to data URLs and assigns the
    result to the ``_markdown`` prop through the generic setter. Text without an image link is sent as
    it is (the rewrite would not change it) through :func:`prop_sender`; text with one goes through the
    public setter.
    """
    try:
        handle._content  # noqa: B018 - is this viser's markdown handle?
        send = prop_sender(handle, "_markdown")
    except AttributeError:  # pragma: no cover - another viser (or a test double)
        send = None

    def public(content: str) -> None:
        handle.content = content

    if send is None:
        return public

    def fast(content: str) -> None:
        if "![" in content:
            public(content)
            return
        handle._content = content
        send(content)

    return fast
