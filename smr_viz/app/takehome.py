"""Take it home: download the run (CSV), its settings (a scenario file) and a replay (HTML); load a scenario file.

The folder's buttons never read the simulator: a download posts a :class:`~smr_viz.app.loop.Snapshot` to the
robot's loop, which hands over copies of the run at its next step boundary (the recorded rows and
:meth:`~smr_viz.scenarios.Scenario.from_simulator`), and the file is made from them off the stepping thread,
by the core's own writers: the CSV is :meth:`~smr_viz.trace.Trace.to_csv` (what ``smr-viz simulate --out
x.csv`` writes), the scenario file :meth:`~smr_viz.scenarios.Scenario.to_json`, the replay
:func:`~smr_viz.app.replay.replay_html`. An uploaded scenario is read by
:func:`~smr_viz.scenarios.scenario_from_bytes`, the command line's reader (size, UTF-8, nesting, JSON, keys,
ranges), and tried on the simulator a loop would build for it (:func:`~smr_viz.app.loop.live_simulator`)
before anything changes: a file refused is reported with the reason and the running robot is left as it was.
The upload's name is only shown (escaped, cut); no file is opened by any name a client sends, and the names of
the downloads are made from the scenario's name with every character but letters, digits, ``-`` and ``_``
replaced.

Settings remembered per browser: "Remember in this browser" stores the scenario file of the settings in force
in the browser's localStorage (viser's ``client.local_storage``); on the next visit the folder offers to load
it, read by the same reader as an upload.
"""

from __future__ import annotations

import html
import re
import threading
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from ..scenarios import MAX_FILE_BYTES, Scenario, ScenarioError, scenario_from_bytes
from . import tabs
from .guard import NOTE_LIMIT, GuiGuard
from .loop import Command, RunSnapshot, Snapshot, live_simulator
from .replay import MAX_REPLAY_SECONDS, ReplayError, replay_html

__all__ = ["TakeHome", "file_stem", "replay_command", "SNAPSHOT_TIMEOUT", "STORAGE_KEY"]

SNAPSHOT_TIMEOUT = 5.0  # s a download waits for the robot's loop to hand over the run (it does within a frame)
STORAGE_KEY = "smr-viz.scenario"  # the browser's localStorage key of the remembered settings
STORAGE_TIMEOUT = 30.0  # s to wait for a browser to answer a localStorage read (a busy page takes seconds)
_REPLAYS = threading.BoundedSemaphore(1)  # replays built at once in this process (each takes a core for ~1 s)


def file_stem(name: str) -> str:
    """A download's file name stem from a scenario's name: letters, digits, ``-`` and ``_`` only, at most 60."""
    stem = re.sub(r"[^A-Za-z0-9_-]+", "-", name).strip("-")[:60]
    return stem or "run"


def replay_command(snap: RunSnapshot, path: str) -> str:
    """The command that replays the downloaded scenario file with the samples of the live run."""
    sample = snap.dt * snap.record_every
    extra = "" if abs(sample - 0.01) < 1e-12 else f" --sample-dt {sample:g}"
    return f"smr-viz simulate {path} --out replayed.csv{extra}"


def _md(text: str) -> str:
    """Text shown in markdown as it is (no markup, no HTML from a name or a message)."""
    return re.sub(r"([\\`*_\[\]#|~])", r"\\\1", html.escape(text, quote=False))


def _refusal(why: str) -> str:
    return f"**Scenario file not loaded:** {_md(why)}"


class TakeHome:
    """The "Take it home" controls of one robot, built into ``gui`` where the caller opened a folder.

    ``post`` hands commands to the robot's loop; ``load(scenario)`` shows a scenario in the panel and starts it
    (:meth:`smr_viz.app.panel.Panel.load`); ``guard`` lets the upload button's files through (sized) and
    nothing else. ``wait`` is how long a download waits for the loop.
    """

    def __init__(
        self,
        gui: Any,
        post: Callable[[Command], None],
        load: Callable[[Scenario], None],
        guard: GuiGuard | None = None,
        *,
        wait: float = SNAPSHOT_TIMEOUT,
    ) -> None:
        self._post = post
        self._load = load
        self._wait = wait
        self._remembered: Scenario | None = None
        gui.add_markdown(
            "Take the run home: its samples as CSV (the columns of `smr-viz simulate --out`), its settings as a "
            "scenario file (`smr-viz simulate FILE` replays it), or a replay that plays in any browser, "
            f"without this server (the last {MAX_REPLAY_SECONDS:g} s). Load a scenario file to run it here."
        )
        self.gui_csv = gui.add_button("Download run (CSV)", icon="table", hint="the samples of this run so far")
        self.gui_scenario = gui.add_button(
            "Download settings (JSON)", icon="file-code", hint="the settings in force as a scenario file"
        )
        self.gui_replay = gui.add_button(
            "Download replay (HTML)", icon="movie", hint="the run as a 3D replay that plays without a server"
        )
        self.gui_upload = gui.add_upload_button(
            "Load a scenario file", icon="upload", mime_type="application/json",
            hint=f"a scenario .json file (at most {MAX_FILE_BYTES / 1e6:g} MB), as smr-viz simulate reads it",
        )  # fmt: skip
        self.gui_remember = gui.add_button(
            "Remember in this browser", icon="device-floppy", hint="keep these settings for your next visit"
        )
        self.gui_restore = gui.add_button("Load remembered settings", icon="history")
        self.gui_restore.visible = False  # until the browser says it remembers settings
        self.gui_info = gui.add_markdown(" ")
        self.gui_csv.on_click(lambda e: self.download_csv(e.client))
        self.gui_scenario.on_click(lambda e: self.download_scenario(e.client))
        self.gui_replay.on_click(lambda e: self.download_replay(e.client))
        self.gui_upload.on_upload(lambda e: self.upload(e.target.value.name, e.target.value.content, e.client))
        self.gui_remember.on_click(lambda e: self.remember(e.client))
        self.gui_restore.on_click(lambda e: self.restore(e.client))
        if guard is not None:
            guard.allow_upload(self.gui_upload, MAX_FILE_BYTES, lambda _id, why: self._say(_refusal(why)))

    # ---- what the loop hands over ----------------------------------------------------------------
    def snapshot(self) -> RunSnapshot:
        """The run as the loop has it now (TimeoutError if the loop does not answer within ``wait``)."""
        reply: Future[RunSnapshot] = Future()
        self._post(Snapshot(reply))
        try:
            return reply.result(timeout=self._wait)
        except FutureTimeout:
            reply.cancel()
            raise TimeoutError(f"the robot's loop did not hand over its run within {self._wait:g} s") from None

    def _say(self, text: str) -> None:
        self.gui_info.content = text

    def _refuse(self, client: Any, title: str, why: str) -> None:
        self._say(f"**{_md(title)}:** {_md(why)}")
        if client is not None:
            client.add_notification(title, why[:NOTE_LIMIT], color="red", auto_close_seconds=12.0)

    def _send(self, client: Any, filename: str, content: bytes) -> None:
        if client is not None:
            client.send_file_download(filename, content, save_immediately=True)

    # ---- downloads --------------------------------------------------------------------------------
    def _snap(self, client: Any, what: str) -> RunSnapshot | None:
        try:
            return self.snapshot()
        except TimeoutError as e:
            self._refuse(client, f"No {what}", f"{e}; try again")
            return None

    def download_csv(self, client: Any) -> bytes | None:
        """Send the run's samples as CSV (Trace.to_csv, the header of TRACE_FIELDS); returns what was sent."""
        snap = self._snap(client, "CSV")
        if snap is None:
            return None
        content = snap.trace.to_csv().encode()
        name = f"{file_stem(snap.scenario.name if snap.scenario else 'run')}-run.csv"
        self._send(client, name, content)
        t = snap.trace["t"]
        span = f"t = {t[0]:.2f} to {t[-1]:.2f} s" if len(t) else "no samples"
        self._say(f"Sent {_md(name)}: {len(t)} samples, {_md(span)}, a row every {snap.dt * snap.record_every:g} s.")
        return content

    def download_scenario(self, client: Any) -> bytes | None:
        """Send the settings in force and the pushes since the reset as a scenario file; returns what was sent."""
        snap = self._snap(client, "scenario file")
        if snap is None:
            return None
        if snap.scenario is None:
            self._refuse(client, "No scenario file", snap.error)
            return None
        content = snap.scenario.to_json().encode()
        name = f"{file_stem(snap.scenario.name)}.json"
        self._send(client, name, content)
        lines = [f"Sent {_md(name)}. Replay it with `{replay_command(snap, name)}`."]
        if snap.changed_at is not None:
            lines.append(
                f"A setting changed at t = {snap.changed_at:.2f} s: the file runs the whole run with the settings "
                "now in force, so its replay differs from this run from the start (press Reset for a run that "
                "replays exactly)."
            )
        elif snap.dt_waits:
            lines.append("The new dt waits for Reset: the file runs with it, this run did not.")
        else:
            lines.append("It replays this run bit for bit.")
        if snap.pending:
            lines.append(f"Not in the file (waiting for Reset): {_md(', '.join(snap.pending))}.")
        self._say("  \n".join(lines))
        return content

    def download_replay(self, client: Any) -> bytes | None:
        """Build the run's HTML replay (off the stepping thread; one at a time) and send it; returns what was sent."""
        snap = self._snap(client, "replay")
        if snap is None:
            return None
        if not _REPLAYS.acquire(timeout=30.0):
            self._refuse(client, "No replay", "another replay is being made; try again in a moment")
            return None
        try:
            self.gui_replay.disabled = True
            self._say("Making the replay ...")
            name = snap.scenario.name if snap.scenario is not None else "run"
            t = snap.trace["t"]
            title = f"smr-viz replay: {name}, t = {t[0]:.1f} to {t[-1]:.1f} s" if len(t) else name
            g = snap.goal
            content = replay_html(snap.trace, snap.robot, (g.x, g.y, g.psi), title)
        except ReplayError as e:
            self._refuse(client, "No replay", str(e))
            return None
        finally:
            self.gui_replay.disabled = False
            _REPLAYS.release()
        filename = f"{file_stem(name)}-replay.html"
        self._send(client, filename, content)
        self._say(f"Sent {_md(filename)} ({len(content) / 1e6:.1f} MB): open it in a browser, no server needed.")
        return content

    # ---- uploads ----------------------------------------------------------------------------------
    def upload(self, name: Any, content: Any, client: Any) -> Scenario | None:
        """Read an uploaded scenario file as the command line reads one, try it on a loop's simulator, then load
        it; a refused file changes nothing and says why. Returns the scenario loaded."""
        label = name if isinstance(name, str) and name else "the uploaded file"
        try:
            scn = scenario_from_bytes(content, label)
            live_simulator(scn)  # what the loop will build: refuse here what it would refuse there
        except ScenarioError as e:
            self._refuse(client, "Scenario file not loaded", str(e))
            return None
        except ValueError as e:
            self._refuse(client, "Scenario file not loaded", f"{label}: {e}")
            return None
        self._load(scn)
        self._say(f"Loaded **{_md(scn.name)}** from {_md(label[:60])}.")
        return scn

    # ---- remembered per browser -------------------------------------------------------------------
    def remember(self, client: Any) -> str | None:
        """Store the settings in force in the browser (its localStorage); returns the text stored."""
        snap = self._snap(client, "settings to remember")
        if snap is None or client is None:
            return None
        if snap.scenario is None:
            self._refuse(client, "Nothing remembered", snap.error)
            return None
        text = snap.scenario.replace(pushes=()).to_json()
        client.local_storage.set_item(STORAGE_KEY, text)
        self._say(f"This browser remembers **{_md(snap.scenario.name)}** (without its pushes).")
        return text

    async def offer_remembered(self, client: Any) -> Scenario | None:
        """Read the browser's remembered settings (on the event loop, once the connect callback has returned) and
        offer them with the restore button; a missing, unreadable or invalid entry offers nothing."""
        try:
            text = await tabs.read_item(client, STORAGE_KEY, STORAGE_TIMEOUT)
        except (RuntimeError, TimeoutError):  # the tab left, or its browser keeps no storage
            return None
        if not isinstance(text, str) or not text:
            return None
        try:
            scn = scenario_from_bytes(text.encode(), "remembered settings")
        except ScenarioError:
            return None
        self._remembered = scn
        self.gui_restore.label = f"Load remembered: {scn.name[:40]}"
        self.gui_restore.visible = True
        return scn

    def restore(self, client: Any) -> Scenario | None:
        scn = self._remembered
        if scn is None:
            return None
        try:
            live_simulator(scn)
        except ValueError as e:
            self._refuse(client, "Remembered settings not loaded", str(e))
            return None
        self._load(scn)
        self._say(f"Loaded the settings this browser remembered: **{_md(scn.name)}**.")
        return scn
