"""The clinician dashboard: a viser server with a log-in gate, per-tab state and idle logout.

Every browser tab is a viser client with its own GUI and scene. Until a clinician logs in, a
tab shows only the log-in form, the emergency-stop button and the station's banner; patient
data and the live view are built per tab after log-in and torn down on log-out or idle
timeout. One control thread steps the station at 60 Hz through the session runner (on the
live station, :class:`StationSessionRunner` mirroring the station's session service; in
process, :class:`SessionRunner`); one UI thread pushes the live state to every tab and the
patient screen at 10 Hz and enforces the idle timeout. A tab whose refresh fails is logged
and skipped: the others keep refreshing.

The banner on top of every tab (and the patient screen's message) says, in red, when an
emergency or protective stop is latched, and when the station is degraded: a station
process missing or restarting, or the dashboard's own link to it reconnecting.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from html import escape

import numpy as np
import viser
from numpy.typing import NDArray
from sqlalchemy.orm import Session, sessionmaker

from myoreach.live.settings import LiveSettings
from myoreach.live.station_health import read_health
from myoreach.patient import ActivationGrid
from myoreach.services.accounts import MIN_PASSWORD_LEN
from myoreach.services.login import LoginRefused
from myoreach.storage import make_engine, make_session_factory
from myoreach.tasks import TaskPath
from myoreach_dashboard.accounts_panel import AccountsPanel
from myoreach_dashboard.auth import ClientLogin, ClinicianAuthenticator
from myoreach_dashboard.browser_script import install_browser_script
from myoreach_dashboard.calibration import RegionModel
from myoreach_dashboard.calibration_panel import CalibrationPanel
from myoreach_dashboard.emg_chain import EmgChain, chain_config
from myoreach_dashboard.emg_recording import SessionEmgRecorder
from myoreach_dashboard.page_security import harden_viser
from myoreach_dashboard.patient_emg import PatientEmg, load_grid
from myoreach_dashboard.patient_screen import PatientScreen
from myoreach_dashboard.patient_view import PatientViewScene
from myoreach_dashboard.patients_panel import PatientsPanel
from myoreach_dashboard.records import PatientRecords, Viewer
from myoreach_dashboard.relay_station import RelayStation
from myoreach_dashboard.runner import SessionRunner
from myoreach_dashboard.session_panel import EmgEnvelopeBuffer, SessionPanel
from myoreach_dashboard.settings import DashboardSettings
from myoreach_dashboard.sim_station import SimStation
from myoreach_dashboard.station import LocalStation, StationState, StationView
from myoreach_dashboard.station_runner import StationSessionRunner
from myoreach_dashboard.ur5_scene import Ur5Scene
from myoreach_models.registry import ModelRegistry
from myoreach_sim.ur5_model import HANDLE_HEIGHT

#: Control period of the station loop [s] (the paper's robot log rate, 60 Hz).
CONTROL_DT = 1.0 / 60.0
#: Period of the GUI refresh [s].
UI_DT = 0.1
#: Period of the station health file's read [s].
HEALTH_DT = 1.0

_log = logging.getLogger("myoreach.dashboard")

#: The dashboard's opening view [m, robot base frame]: from the front right, looking at the
#: arm and the workspace, shifted to the screen's right by 0.25 m so that the arm and the
#: table stand left of the control panel (at 1024×768 the panel covered the arm's base).
_VIEW_SHIFT = 0.25 * np.array([0.822, 0.569, 0.0])  # the screen's right, on the floor
CAMERA_POSITION: tuple[float, float, float] = tuple(np.array([0.45, -1.1, 0.55]) + _VIEW_SHIFT)
CAMERA_LOOK_AT: tuple[float, float, float] = tuple(np.array([0.0, -0.45, 0.1]) + _VIEW_SHIFT)



@dataclass
class ClientContext:
    """State of one browser tab."""

    client: viser.ClientHandle
    login: ClientLogin
    patient_id: int | None = None
    patient_code: str | None = None
    patients: PatientsPanel | None = None
    session: SessionPanel | None = None
    calibration: CalibrationPanel | None = None
    view: PatientViewScene | None = None
    arm: Ur5Scene | None = None
    path_name: str | None = None
    refreshed_session: int | None = None
    banner: viser.GuiHtmlHandle | None = None
    banner_html: str = ""
    own_password: tuple[viser.GuiTextHandle, ...] = ()
    """The "My password" fields: current, new, repeated."""
    lock: threading.Lock = field(default_factory=threading.Lock)
    logout_lock: threading.Lock = field(default_factory=threading.Lock)
    """Held while the tab decides to log out on its own (a changed account) or because of
    its own password change, so the last notice shown is the one that applies."""


class DashboardApp:
    """Clinician dashboard and patient screen.

    Args:
        settings: host, ports, idle timeout, database URL.
        session_factory: database sessions (default: from ``settings.database_url``).
        station: the station to drive (default: ``settings.station``: a
            :class:`RelayStation` on the live station's relay, or an in-process one).
        grid: the virtual patient's activation grid (default: cached in ``data_dir``).

    Raises:
        RelayStationError: relay mode without a station token.
    """

    def __init__(
        self,
        settings: DashboardSettings,
        session_factory: sessionmaker[Session] | None = None,
        station: StationView | RelayStation | None = None,
        grid: ActivationGrid | None = None,
    ) -> None:
        self.settings = settings
        self.session_factory = session_factory or make_session_factory(
            make_engine(settings.database_url)
        )
        engine = self.session_factory.kw.get("bind") or make_engine(settings.database_url)
        self.registry = ModelRegistry(engine, settings.data_dir / "models")
        self.records = PatientRecords(self.session_factory)
        self.authenticator = ClinicianAuthenticator(self.session_factory, settings)
        if station is None and settings.station == "relay":
            station = RelayStation.from_settings(LiveSettings())
        self.station: StationView | RelayStation = station or (
            SimStation()
            if settings.station == "sim"
            else LocalStation(speed=settings.follower_speed)
        )
        self.relay = self.station if isinstance(self.station, RelayStation) else None
        self.grid = grid or load_grid(settings.data_dir)
        # relay mode: the EMG, the classifier and the patient are the station's processes
        self.patient_emg = (
            None if self.relay is not None else PatientEmg(self.grid, mains_hz=settings.mains_hz)
        )
        self.runner: SessionRunner | StationSessionRunner
        if isinstance(self.station, RelayStation):
            self.runner = StationSessionRunner(self.station, self.records, settings.trial_timeout_s)
        else:
            self.runner = SessionRunner(
                self.station, self.records, settings.trial_timeout_s,
                patient=self.patient_emg, patient_for=self._virtual_patient,
            )  # fmt: skip
        # in-process modes: the session's EMG is the virtual patient's, stored here (for
        # the EDF+ export); in relay mode the station's recorder stores it
        self.emg_recorder = SessionEmgRecorder(self.records) if self.relay is None else None
        self.emg = EmgEnvelopeBuffer()
        self._emg_lock = threading.Lock()
        self._contexts: dict[int, ClientContext] = {}
        self._contexts_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.server: viser.ViserServer | None = None
        self.patient_screen: PatientScreen | None = None
        self.loop_errors: deque[str] = deque(maxlen=20)
        self._health_read = 0.0
        self._health_line = ""

    def _virtual_patient(self, patient_id: int) -> PatientEmg:
        """The virtual stand-in of patient ``patient_id`` (seed = id, as in the calibration
        wizard), so the chain classifies the EMG of the person it was calibrated on."""
        return PatientEmg(self.grid, seed=patient_id, mains_hz=self.settings.mains_hz)

    # --- lifecycle --------------------------------------------------------------------------
    def start(self) -> None:
        """Open both servers and start the control and UI threads."""
        s = self.settings
        s.ensure_data_dir()  # owner-only (0700 / 0600), fixed if looser
        harden_viser(s.allowed_hosts, s.dashboard_host)  # CSP, Host and Origin checks
        self.server = viser.ViserServer(
            host=s.dashboard_host, port=s.dashboard_port, label="MyoReach", verbose=False
        )
        self.server.gui.configure_theme(control_width="large", show_share_button=False)
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self.patient_screen = PatientScreen(
            s.dashboard_host, s.patient_screen_port, on_steer=self._patient_screen_steer
        )
        for target, name in ((self._control_loop, "control"), (self._ui_loop, "ui")):
            t = threading.Thread(target=target, name=f"dashboard-{name}", daemon=True)
            t.start()
            self._threads.append(t)

    def stop(self) -> None:
        """Stop the threads and both servers."""
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5.0)
        if self.server is not None:
            self.server.stop()
        if self.patient_screen is not None:
            self.patient_screen.stop()
        if self.emg_recorder is not None:
            self.emg_recorder.close()
        close = getattr(self.station, "close", None)
        if callable(close):
            close()

    @property
    def url(self) -> str:
        """URL of the clinician dashboard."""
        assert self.server is not None, "call start() first"
        return f"http://{self.settings.dashboard_host}:{self.server.get_port()}/"

    @property
    def patient_screen_url(self) -> str:
        """URL of the patient screen."""
        assert self.patient_screen is not None, "call start() first"
        return f"http://{self.settings.dashboard_host}:{self.patient_screen.port}/"

    # --- clients ------------------------------------------------------------------------------
    def _on_connect(self, client: viser.ClientHandle) -> None:
        ctx = ClientContext(client=client, login=ClientLogin(self.settings.idle_timeout_s))
        with self._contexts_lock:
            self._contexts[client.client_id] = ctx
        self._show_login(ctx, "")

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._contexts_lock:
            self._contexts.pop(client.client_id, None)

    def _add_estop(self, ctx: ClientContext) -> None:
        button = ctx.client.gui.add_button("EMERGENCY STOP", color="red", order=-100.0)
        button.on_click(lambda _: self._emergency_stop())
        ctx.banner = ctx.client.gui.add_html("", order=-99.0)
        ctx.banner_html = ""

    def _emergency_stop(self) -> None:
        """The red button of every tab: never waits on a lock or the network."""
        try:
            self.runner.emergency_stop()
        except Exception as e:  # shown on every tab; the station's own rules stop the arm
            self.loop_errors.append(f"emergency stop: {e!r}")
            _log.exception("emergency stop failed")

    def _show_login(self, ctx: ClientContext, notice: str) -> None:
        gui = ctx.client.gui
        with ctx.lock:
            gui.reset()
            ctx.client.scene.reset()
            ctx.patients = ctx.session = ctx.calibration = None
            ctx.view = ctx.arm = None
            ctx.patient_id = ctx.patient_code = ctx.path_name = None
            gui.set_panel_label("MyoReach — clinician log-in")
            self._add_estop(ctx)
            gui.add_markdown("### Log in with your clinician account")
            username = gui.add_text("Username", "")
            password = gui.add_text("Password", "")
            button = gui.add_button("Log in")
            message = gui.add_markdown(notice)
            install_browser_script(gui, password=password)  # masked; also the arrow keys

        def attempt(_: object) -> None:
            clinician = self.authenticator.authenticate(
                username.value, password.value, tab=str(ctx.client.client_id)
            )
            if clinician is None or isinstance(clinician, LoginRefused):
                password.value = ""  # type: ignore[misc]  # viser's setter follows another def
                message.content = (
                    "**Invalid username or password.**"
                    if clinician is None
                    else f"**Too many attempts: try again in {clinician.retry_after_s} s.**"
                )
                return
            ctx.login.log_in(clinician)
            self._show_dashboard(ctx)

        button.on_click(attempt)

    def _show_dashboard(self, ctx: ClientContext) -> None:
        clinician = ctx.login.clinician
        assert clinician is not None
        client, gui = ctx.client, ctx.client.gui
        with ctx.lock:
            gui.reset()
            gui.set_panel_label(f"MyoReach — {clinician.username}")
            self._add_estop(ctx)
            logout = gui.add_button("Log out")
            logout.on_click(lambda _: self._logout(ctx, "Logged out.", revoke=True))
            tabs = gui.add_tab_group()

            def opened(pid: int, code: str) -> None:
                ctx.patient_id = pid
                ctx.patient_code = code

            def plan_changed() -> None:  # the Session tab re-reads today's plan
                if ctx.session is not None:
                    ctx.session.plan_changed()

            with tabs.add_tab("Patients"):
                viewer = Viewer(clinician.id, clinician.username, clinician.role)
                ctx.patients = PatientsPanel(
                    client, self.records, opened, ctx.login.touch, viewer, plan_changed
                )
            with tabs.add_tab("Session"):
                ctx.session = SessionPanel(
                    client,
                    self.runner,
                    self.records,
                    lambda: ctx.patient_id,
                    clinician.id,
                    ctx.login.touch,
                    actor=clinician.username,
                    viewer=viewer,
                )
            with tabs.add_tab("Calibration"):
                ctx.calibration = CalibrationPanel(
                    client,
                    self.records,
                    lambda: ctx.patient_id,
                    self.settings.data_dir / "recordings",
                    self.settings.mains_hz,
                    self.settings.calibration_speedup,
                    ctx.login.touch,
                    self.grid,
                    registry=self.registry,
                    on_trained=self._use_models,
                    station=self.station,
                    session_factory=self.session_factory,
                    reader=clinician.username,
                    patient_code=lambda: ctx.patient_code,
                )
            masked = self._add_own_password(ctx)
            if clinician.role == "admin":
                with tabs.add_tab("Accounts"):
                    accounts = AccountsPanel(
                        client,
                        self.session_factory,
                        self.authenticator.gate.passwords,
                        clinician.username,
                        ctx.login.touch,
                    )
                    masked += accounts.password_fields
            install_browser_script(gui, masked)  # arrow keys steer (idempotent per page)
            client.scene.set_up_direction("+z")
            client.scene.add_grid("/floor", width=2.0, height=2.0, cell_size=0.1)
            ctx.arm = Ur5Scene(client.scene, "/ur5")
            ctx.view = PatientViewScene(client.scene, "/patient_view", z=HANDLE_HEIGHT)
            client.camera.position = CAMERA_POSITION
            client.camera.look_at = CAMERA_LOOK_AT

    def contexts(self) -> list[ClientContext]:
        """The open tabs' states (a snapshot of the list)."""
        with self._contexts_lock:
            return list(self._contexts.values())

    def _use_models(self, models: list[RegionModel]) -> None:
        """Trained L/M/R models drive the ``chain`` intent source from now on."""
        fitted = {m.region: live for m in models if (live := m.live_model()) is not None}
        if fitted:
            self.runner.set_chain(EmgChain(fitted, chain_config(self.settings.mains_hz)))

    def _add_own_password(self, ctx: ClientContext) -> tuple[viser.GuiTextHandle, ...]:
        """The "My password" folder: change the logged-in account's own password (then log
        in again with it); returns its password fields (to be masked)."""
        gui = ctx.client.gui
        with gui.add_folder("My password", expand_by_default=False):
            current = gui.add_text("Current password", "")
            new = gui.add_text(f"New password ({MIN_PASSWORD_LEN}+ characters)", "")
            repeated = gui.add_text("Repeat the new password", "")
            button = gui.add_button("Change my password")
            message = gui.add_markdown("")
        ctx.own_password = (current, new, repeated)

        def change(_: object) -> None:
            ctx.login.touch()
            clinician = ctx.login.clinician
            if clinician is None:
                return
            why = self.authenticator.change_own_password(
                clinician, current.value, new.value, repeated.value, str(ctx.client.client_id)
            )
            if why is not None:
                for f in (current, new, repeated):
                    f.value = ""  # type: ignore[misc]  # viser's setter follows another def
                message.content = f"**{why}**"
                return
            # changed: the log-out below removes the form and its fields with it (emptying
            # them first told a watcher "refused" for a moment before the notice came)
            with ctx.logout_lock:
                self._logout(ctx, "**Password changed: log in with the new one.**")

        button.on_click(change)
        return current, new, repeated

    def _logout(self, ctx: ClientContext, notice: str, revoke: bool = False) -> None:
        """Show the log-in form again; ``revoke``: an explicit log-out, which ends every
        token and dashboard log-in of the account (an idle time-out ends this tab only)."""
        clinician = ctx.login.clinician
        ctx.login.log_out()
        if revoke and clinician is not None:
            self.authenticator.log_out(clinician)
        self._show_login(ctx, notice)

    # --- loops --------------------------------------------------------------------------------
    def _control_loop(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                state = self.runner.tick(CONTROL_DT)
                with self._emg_lock:
                    self.emg.push(state.emg)
                sid, status = self.runner.session_id, self.runner.status
                if self.emg_recorder and sid is not None and status in ("running", "paused"):
                    self.emg_recorder.push(sid, state.emg)
            except Exception as e:  # keep the station loop alive; the error is shown
                self.loop_errors.append(f"control: {e!r}")
                _log.exception("control loop")
                self._emergency_stop()
            next_t += CONTROL_DT
            delay = next_t - time.monotonic()
            if delay < -1.0:  # far behind (machine stalled): do not try to catch up
                next_t = time.monotonic()
            self._stop.wait(max(0.0, delay))

    def _ui_loop(self) -> None:
        while not self._stop.wait(UI_DT):
            try:
                self._refresh()
            except Exception as e:  # never stop refreshing
                self.loop_errors.append(f"ui: {e!r}")
                _log.exception("ui loop")
            self._store_emg()

    def _store_emg(self) -> None:
        """Write the session's EMG blocks (all of it once no session runs)."""
        rec = self.emg_recorder
        if rec is None:
            return
        if self.runner.status in ("running", "paused"):
            rec.flush()
        else:
            rec.close()
        while rec.errors:
            self.loop_errors.append(f"emg: {rec.errors.pop(0)}")

    def banner_html(self, safety: str) -> str:
        """The banner every tab shows: a latched stop in red, a degraded station in amber;
        empty when all is well."""
        parts = []
        if safety == "emergency_stop":
            parts.append(
                '<div style="background:#c62828;color:#fff;padding:8px;font-weight:700;'
                'border-radius:4px">EMERGENCY STOP LATCHED: the arm holds. Check the patient, '
                "then press Reset emergency stop (Session tab).</div>"
            )
        problem = self.station_problem()
        if problem:
            parts.append(
                '<div style="background:#ff8f00;color:#000;padding:6px;border-radius:4px">'
                f"Station degraded: {escape(problem)}</div>"
            )
        return "".join(parts)

    def station_problem(self) -> str:
        """What is wrong with the station now (empty: nothing): the runner's view (link,
        missing processes) and the supervisor's health file (restarts, failures)."""
        problem = self.runner.station_problem()
        now = time.monotonic()
        if now - self._health_read > HEALTH_DT:
            self._health_read = now
            h = read_health(self.settings.data_dir)
            line = h.message if h.state in ("degraded", "failed") else ""
            self._health_line = line.removeprefix("station degraded: ")
        return "; ".join(x for x in (problem, self._health_line) if x)

    def _refresh(self) -> None:
        state = self.station.state()
        trail = list(self.runner.trail)
        path = self.runner.path if self.runner.status != "idle" else None
        with self._emg_lock:
            emg = self.emg.uplot_data()
        with self._contexts_lock:
            contexts = list(self._contexts.values())
        banner = self.banner_html(state.safety)
        cue: tuple[str, int | None] | None = None
        for ctx in contexts:
            try:
                tab_cue = self._refresh_tab(ctx, state, trail, path, emg, banner)
            except Exception as e:  # one tab's failure never stops another's refresh
                self.loop_errors.append(f"tab {ctx.client.client_id}: {e!r}")
                _log.exception("refresh of tab %s", ctx.client.client_id)
                continue
            if tab_cue is not None:
                cue = tab_cue
        if self.patient_screen is not None:
            message = {
                "running": "Follow the blue path",
                "paused": "Paused",
                "emergency_stop": "Stopped",
                "finished": "Well done!",
            }.get(self.runner.status, "Please wait")
            target: int | None = None
            if cue is not None and self.runner.status not in ("running", "paused"):
                message, target = cue
            stopped = state.safety == "emergency_stop"
            if stopped:
                message, target = "STOPPED - please wait for your therapist", None
            self.patient_screen.set_alarm(
                "The robot is stopped. Please let go of the handle and wait for your therapist."
                if stopped else None
            )  # fmt: skip
            self.patient_screen.update(path, state.handle_xy, trail, message, target)
            self.patient_screen.set_steering(self._person_steers())

    def _person_steers(self) -> bool:
        """A session runs in which a person steers ("be the patient")."""
        plan = self.runner.plan
        return self.runner.status == "running" and plan is not None and plan.source != "virtual"

    def _patient_screen_steer(self, intent: int) -> None:
        """A direction held on the patient screen: the runner takes it while a person steers
        the running session (checked again here: the session may have just ended)."""
        if self._person_steers():
            self.runner.set_manual_intent(intent)

    def _refresh_tab(
        self,
        ctx: ClientContext,
        state: StationState,
        trail: list[NDArray[np.float64]],
        path: TaskPath | None,
        emg: tuple[NDArray[np.float64], ...],
        banner: str,
    ) -> tuple[str, int | None] | None:
        """Refresh one tab; the patient screen's line and target of the calibration cue it
        runs, if any."""
        if ctx.login.expired():
            self._logout(ctx, "Logged out after inactivity.")
            return None
        clinician = ctx.login.clinician
        if clinician is not None and ctx.login.check_due():
            now = self.authenticator.still_authorized(clinician)
            if now is None:
                with ctx.logout_lock:  # unless this tab's own change logged it out meanwhile
                    if ctx.login.clinician is clinician:
                        self._logout(
                            ctx, "Your account was changed or logged out: please log in again."
                        )
                return None
            ctx.login.clinician = now
        with ctx.lock:
            if ctx.banner is not None and banner != ctx.banner_html:
                ctx.banner.content = banner
                ctx.banner_html = banner
            if not ctx.login.logged_in or ctx.session is None or ctx.view is None:
                return None
            with ctx.client.atomic():
                name = None if path is None else path.name
                if name != ctx.path_name:
                    ctx.view.show_path(path)
                    ctx.path_name = name
                ctx.view.update(state.handle_xy, trail)
                if ctx.arm is not None:
                    ctx.arm.update(state.q)
                ctx.session.update(state, emg, ctx.patient_code)
            cue: tuple[str, int | None] | None = None
            if ctx.calibration is not None:
                ctx.calibration.update()
                cue = ctx.calibration.patient_cue()
            finished = self.runner.session_id if self.runner.status != "running" else None
            plan = self.runner.plan
            if (
                finished is not None
                and finished != ctx.refreshed_session
                and plan is not None
                and plan.patient_id == ctx.patient_id
                and ctx.patients is not None
            ):
                ctx.refreshed_session = finished
                ctx.patients.show(plan.patient_id)
            return cue
