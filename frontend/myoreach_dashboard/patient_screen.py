"""The patient screen: a second browser view (own port) with only path, targets and cursor.

It shows no patient data: the camera looks straight down on the workspace (forward, +y, at
the top of the screen, as the patient sees the table) and stays there (a view turned by the
keys or the mouse goes back), with large markers and no controls. During a calibration cue
the target to push towards is green and the line says so in plain words.
While an emergency or protective stop is latched, a red banner that cannot be dismissed
says so on every patient-screen tab (:meth:`PatientScreen.set_alarm`).

"Be the patient" on this screen too: while a session runs in which a person steers (the
clinician's "Who steers" is "you, with the arrow buttons" or "you, through the EMG
classifier"), the screen's panel opens with the steering buttons, and the arrow keys hold a
direction as on the dashboard (:mod:`myoreach_dashboard.browser_script`: each key clicks a
button). The dashboard decides when (:meth:`PatientScreen.set_steering`) and takes a click
only then; at any other time the panel is closed and a click changes nothing.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

import numpy as np
import viser
from numpy.typing import NDArray

from myoreach.tasks import WORKSPACE_CENTER, TaskPath
from myoreach_dashboard.browser_script import install_browser_script
from myoreach_dashboard.patient_view import PatientViewScene
from myoreach_dashboard.session_panel import STEER_OPTIONS

#: The line above the steering buttons.
STEER_HELP = "**Be the patient**: hold the arrow keys (two for a diagonal); Space rests."

#: Height of the top-down camera above the workspace [m].
CAMERA_HEIGHT = 0.36
#: How far a tab's camera may drift from the top view before it is put back [m].
CAMERA_TOLERANCE = 2e-3


class PatientScreen:
    """Viser server of the patient screen on ``host``:``port``; ``on_steer`` gets the
    direction 0..8 a person holds on it (only while :meth:`set_steering` allows it)."""

    def __init__(
        self, host: str, port: int, on_steer: Callable[[int], None] | None = None
    ) -> None:
        self._on_steer = on_steer
        self.steering = False
        """A person may steer from this screen now (:meth:`set_steering`)."""
        self.steer_clicks = 0
        """Steering clicks taken (passed to ``on_steer``)."""
        self._steer: dict[int, tuple[viser.ClientHandle, viser.GuiMarkdownHandle,
                                     viser.GuiButtonGroupHandle]] = {}  # fmt: skip
        self.server = viser.ViserServer(host=host, port=port, label="MyoReach", verbose=False)
        self.server.gui.configure_theme(show_logo=False, show_share_button=False)
        self.server.gui.main_panel.minimize()  # no controls on the patient's monitor
        self.server.scene.set_up_direction("+z")
        self.view = PatientViewScene(self.server.scene, root="/patient_view", z=0.0, size=0.01)
        cx, cy = (float(v) for v in WORKSPACE_CENTER)
        self.banner = self.server.scene.add_label(
            "/message",
            "Please wait",
            position=(cx, cy + 0.19, 0.0),
            font_size_mode="scene",
            font_scene_height=0.03,
            anchor="bottom-center",
        )
        self.message = "Please wait"
        self.camera_resets = 0
        """Times a tab's turned view was put back to the top view."""
        self._path_name: str | None = None
        self.alarm: str | None = None
        self._alarms: dict[int, viser.NotificationHandle] = {}
        self._alarm_lock = threading.Lock()
        """Guards the per-tab handles (alarms and steering) and their state."""
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)

    @property
    def port(self) -> int:
        """The TCP port it listens on."""
        return self.server.get_port()

    def _top_view(self, camera: viser.CameraHandle) -> None:
        cx, cy = (float(v) for v in WORKSPACE_CENTER)
        camera.up_direction = (0.0, 1.0, 0.0)
        camera.position = (cx, cy, CAMERA_HEIGHT)
        camera.look_at = (cx, cy, 0.0)

    def _hold_top_view(self, camera: viser.CameraHandle) -> None:
        """The camera is locked: a view turned by the keys, the mouse or a touch goes back to
        the top view (a view edge-on to the table hid the path until a reload)."""
        cx, cy = (float(v) for v in WORKSPACE_CENTER)
        off = max(
            float(np.max(np.abs(np.asarray(camera.position) - (cx, cy, CAMERA_HEIGHT)))),
            float(np.max(np.abs(np.asarray(camera.look_at) - (cx, cy, 0.0)))),
        )
        if off > CAMERA_TOLERANCE:
            self.camera_resets += 1
            self._top_view(camera)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        self._top_view(client.camera)
        client.camera.on_update(self._hold_top_view)
        with self._alarm_lock:
            if self.alarm is not None:
                self._show_alarm(client, self.alarm)
        if self._on_steer is not None:
            self._add_steering(client)

    def _add_steering(self, client: viser.ClientHandle) -> None:
        gui = client.gui
        help_line = gui.add_markdown(STEER_HELP, visible=False)
        buttons = gui.add_button_group("Steer", options=STEER_OPTIONS, visible=False)
        install_browser_script(gui)
        buttons.on_click(lambda e: self._steer_click(str(e.target.value)))
        with self._alarm_lock:  # registered and shown as the state is now, in one step
            self._steer[client.client_id] = (client, help_line, buttons)
            on = self.steering
            if on:
                help_line.visible = buttons.visible = True
                gui.main_panel.expand()

    def _steer_click(self, label: str) -> None:
        if not self.steering or self._on_steer is None or label not in STEER_OPTIONS:
            return  # the panel was closed meanwhile: a late click moves nothing
        self.steer_clicks += 1
        self._on_steer(STEER_OPTIONS.index(label))

    def set_steering(self, on: bool) -> None:
        """Open (``True``) or close the steering panel on every tab; a click counts only
        while it is open."""
        with self._alarm_lock:
            if on == self.steering:
                return
            self.steering = on
            for client, help_line, buttons in self._steer.values():
                help_line.visible = on
                buttons.visible = on
                if on:
                    client.gui.main_panel.expand()
                else:
                    client.gui.main_panel.minimize()

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._alarm_lock:
            self._alarms.pop(client.client_id, None)
            self._steer.pop(client.client_id, None)

    def _show_alarm(self, client: viser.ClientHandle, text: str) -> None:
        self._alarms[client.client_id] = client.add_notification(
            "STOPPED", text, with_close_button=False, auto_close=False, color="red"
        )

    def set_alarm(self, text: str | None) -> None:
        """Show ``text`` in a red banner on every tab (``None``: take it away)."""
        with self._alarm_lock:
            if text == self.alarm:
                return
            self.alarm = text
            for handle in self._alarms.values():
                handle.remove()
            self._alarms = {}
            if text is not None:
                for client in self.server.get_clients().values():
                    self._show_alarm(client, text)

    def update(
        self,
        path: TaskPath | None,
        cursor_xy: NDArray[np.float64],
        trail: Sequence[NDArray[np.float64]],
        message: str,
        target: int | None = None,
    ) -> None:
        """Show ``path`` (redrawn only when it changes), the cursor, its trail, a message and
        the target to push towards in green (``None``: none)."""
        name = None if path is None else path.name
        if name != self._path_name:
            self.view.show_path(path)
            self._path_name = name
        self.view.update(cursor_xy, trail)
        self.view.highlight(target)
        if message != self.message:
            self.banner.text = message
            self.message = message

    def stop(self) -> None:
        """Stop the server."""
        self.server.stop()
