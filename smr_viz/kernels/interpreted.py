"""The compiled kernels as plain Python, for comparing the fast path with the same code interpreted.

:func:`interpreted_kernels` rebuilds every function of the kernel modules from its source code,
with globals in which every compiled function is replaced by its interpreted twin
(``dispatcher.py_func`` alone would still call compiled callees). It is what ``SMR_VIZ_NO_JIT=1``
gives, without a second process; the tests and benchmarks use it.
"""

from __future__ import annotations

import types

from . import balance, batch, bounded, control, dynamics, integrate, metrics, posture, record, trig

__all__ = ["MODULES", "compiled_kernels", "interpreted_kernels"]

# The kernel modules, in the order they stand on each other.
MODULES: tuple[types.ModuleType, ...] = (
    record, trig, dynamics, balance, posture, bounded, control, metrics, integrate, batch
)  # fmt: skip


def _merged(globals_of: dict[str, dict[str, object]]) -> types.SimpleNamespace:
    merged: dict[str, object] = {}
    for m in MODULES:
        merged.update({k: v for k, v in globals_of[m.__name__].items() if not k.startswith("__")})
    return types.SimpleNamespace(**merged)


def compiled_kernels() -> types.SimpleNamespace:
    """Every function and constant of the kernel modules, in one namespace, as compiled (for the benchmarks)."""
    return _merged({m.__name__: vars(m) for m in MODULES})


def interpreted_kernels() -> types.SimpleNamespace:
    """Every function and constant of the kernel modules, in one namespace, none of them compiled."""
    names = {m.__name__ for m in MODULES}
    new_globals = {m.__name__: dict(vars(m)) for m in MODULES}
    clones: dict[int, types.FunctionType] = {}

    def clone(disp: object) -> types.FunctionType:
        fn = disp.py_func  # type: ignore[attr-defined]
        if id(disp) not in clones:
            g = new_globals[fn.__module__]
            clones[id(disp)] = types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__)
        return clones[id(disp)]

    for g in new_globals.values():
        for name, value in list(g.items()):
            py_func = getattr(value, "py_func", None)
            if py_func is not None and py_func.__module__ in names:
                g[name] = clone(value)
    return _merged(new_globals)
