"""A progress bar on stderr for long commands (tqdm), shown only to a person watching.

:func:`progress` gives a callable that counts work done (integration steps, robot-steps, runs). The bar
is drawn only when stderr is a terminal and the command was not asked to be ``--quiet``, and only once
the work has taken :data:`SHOW_AFTER` seconds (a short command prints nothing); it is erased when the
work ends, so what the command prints on stdout is all that stays. Off a terminal (a pipe, a file, CI)
it draws nothing and costs nothing.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator

__all__ = ["Advance", "progress", "SHOW_AFTER", "NO_PROGRESS"]

Advance = Callable[[int], None]  # called with the amount of work just done
SHOW_AFTER = 1.0  # s of work before the bar appears


def NO_PROGRESS(done: int) -> None:
    """The counter that counts nothing (the default of every function that reports progress)."""


@contextlib.contextmanager
def progress(total: int, what: str, *, quiet: bool = False, unit: str = "step") -> Iterator[Advance]:
    """A counter of ``total`` units of work named ``what``, drawn as a bar on stderr if a person is watching."""
    stream = sys.stderr
    if quiet or not (hasattr(stream, "isatty") and stream.isatty()):
        yield NO_PROGRESS
        return
    from tqdm import tqdm

    with tqdm(
        total=total, desc=what, unit=unit, unit_scale=True, file=stream, delay=SHOW_AFTER, leave=False,
        dynamic_ncols=True, mininterval=0.2,
    ) as bar:  # fmt: skip

        def advance(done: int) -> None:
            bar.update(done)

        yield advance
