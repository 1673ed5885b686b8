"""Stand-ins for viser's scene and GUI APIs: they take the calls the app makes and keep what was set."""

from __future__ import annotations

from typing import Any


class Event:
    """What viser passes to a callback: the client that made the change (None: the server wrote the value)."""

    def __init__(self, target: Any = None, client_id: int | None = 1, client: Any = None) -> None:
        self.target, self.client_id, self.client = target, client_id, client


class FakeNode:
    def __init__(self, log: list[str], name: str) -> None:
        self._log, self.name, self.removed, self.visible = log, name, False, True

    def remove(self) -> None:
        self.removed = True
        self._log.append(f"remove {self.name}")

    def on_update(self, fn):
        return fn

    def on_drag(self, button: str = "left"):
        """viser's scene on_drag: keep the callback (``drags``) for a test to call with a drag event."""

        def register(fn):
            self.drags.append(fn)
            return fn

        return register

    @property
    def drags(self) -> list:
        return self.__dict__.setdefault("_drags", [])


class FakeScene:
    """Records the scene calls of RobotScene (viser's scene API, without a server)."""

    def __init__(self) -> None:
        self.log: list[str] = []
        self.nodes: dict[str, FakeNode] = {}

    def __getattr__(self, method: str):
        def add(name: str, *args: object, **kwargs: object) -> FakeNode:
            self.log.append(f"{method} {name}")
            node = self.nodes[name] = FakeNode(self.log, name)
            return node

        return add


class FakeHandle:
    """A GUI handle: holds the attributes the panel sets; on_update/on_click register callbacks."""

    def __init__(self, label: object = None, value: object = None, **kwargs: object) -> None:
        self.label, self.value, self.visible, self.content = label, value, True, ""
        self.min = kwargs.get("min")
        self.max = kwargs.get("max")
        self.options = kwargs.get("options", ())
        self.kwargs = kwargs
        self.callbacks: list[object] = []

    def on_update(self, fn):
        self.callbacks.append(fn)
        return fn

    on_click = on_update
    on_upload = on_update
    on_trigger = on_update

    def __enter__(self) -> FakeHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def add_tab(self, *args: object, **kwargs: object) -> FakeHandle:
        return FakeHandle()

    def dock_left(self) -> None:
        return None

    def dock_right(self) -> None:
        return None

    def set_width(self, width: float) -> None:
        return None


class FakeGui:
    """viser's GUI API: every add_* gives a FakeHandle; they are kept in ``handles`` (with the method's name)."""

    def __init__(self) -> None:
        self.handles: list[tuple[str, FakeHandle]] = []
        self.main_panel = FakeHandle()

    def __getattr__(self, method: str):
        def add(*args: object, **kwargs: object) -> FakeHandle:
            label = args[0] if args else None
            value = kwargs.get("initial_value", args[1] if len(args) > 1 and method != "add_uplot" else None)
            if method in ("add_markdown", "add_html"):
                h = FakeHandle()
                h.content = "" if label is None else str(label)
            elif method == "add_dropdown":
                h = FakeHandle(label, value, options=tuple(args[1]) if len(args) > 1 else kwargs.get("options", ()))
            else:
                h = FakeHandle(label, value, **kwargs)
            self.handles.append((method, h))
            return h

        return add
