"""The console process: a viser server that shows the latest bus state to every browser.

The console reads the bus (capture frames, robot state, engine status, camera, e-stop,
replay status) and writes only six things: its presence (``ConsoleStatus``, once a
second), the operator lease (``OperatorLease``, every 100 ms while a tab holds control),
the operator's ``TeleopSettings``, ``EStop``, the operator's ``ReplayControl`` while a
replay runs, and a ``ConsoleEvent`` for everything a tab did (the audit trail). It never
imports a bridge, a stage or the engine. Capture → engine → bridge run whether or not it is
up, but the engine moves the arms only while the lease is live (``control.presence``): a
dead, frozen or operator-less console holds the robot.

The e-stop state every tab shows, and the one a re-arm is checked against, is the robot
side's (``robot_estop``: the bridge's and the engine's reports), not the console's memory.

Roles: one tab holds the control lease (``lease.py``) and gets the operator's widgets on
its own ``client.gui``; every other tab is a supervisor and never receives them. Losing
the operator it had (tab closed, silent for ``operator_silence_s``, control released)
makes the console engage the e-stop.

One scene loop, paced by deadlines at ``scene_hz``, draws only the newest message of each
kind, so a slow browser or a burst of frames never builds a backlog and the console's
share of the GIL stays bounded when it shares a process with the engine.
"""

from __future__ import annotations

import errno
import logging
import os
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np
import viser
import zenoh

from gulim_console.bus import keys, messages
from gulim_console.bus.messages import (
    ConsoleEvent,
    ConsoleStatus,
    EStop,
    OperatorLease,
    ReplayControl,
    TeleopSettings,
)
from gulim_console.console import replay_panel, robot_estop, wire_guard
from gulim_console.console.bus_view import BusSnapshot, BusView
from gulim_console.console.camera_panel import CameraPanel
from gulim_console.console.client_address import client_address
from gulim_console.console.controls import OperatorControls, SupervisorView
from gulim_console.console.lease import ControlLease, new_token
from gulim_console.console.light_view import SlowTabNotice
from gulim_console.console.pacing import PacingConfig, TabPacer
from gulim_console.console.panels import StatusPanels, logo_data_uri
from gulim_console.console.plots import SignalHistory, SignalPlots
from gulim_console.console.profile import (
    OperatorProfile,
    ProfileStore,
    default_profile_dir,
    operator_name,
)
from gulim_console.console.scene import OperatorView, RobotView, TargetView, WorkcellView
from gulim_console.errors import ConfigError, ModelError
from gulim_console.robot.model import urdf_path

log = logging.getLogger(__name__)

_Msg = TypeVar("_Msg")

_LOG_FIRST_DRAW_ERRORS = 10


@dataclass(frozen=True)
class ConsoleConfig:
    """Where the console listens and how it draws."""

    host: str = "127.0.0.1"
    port: int = 8080
    scene_hz: float = 40.0
    """Scene redraw rate [Hz]; only new messages cause work. Above the 30 Hz a tab must
    see, so deadline jitter and a slow flush still leave it at 30 or more."""
    operator_offset_m: tuple[float, float, float] = (0.0, -1.3, 0.0)
    """Where the operator skeleton is drawn [m], in yumi_base_link: beside the robot, on its
    right (−Y), at the same scale, feet on the robot's base plane."""
    panel_hz: float = 5.0
    """Status panel refresh rate [Hz]: text changes slower than the eye reads."""
    status_period_s: float = 1.0
    """Period [s] of the ``ConsoleStatus`` presence message."""
    urdf: Path | None = None
    """Robot model; None means the packaged YuMi (``gulim_console.robot.model.urdf_path()``)."""
    operator_token: str | None = None
    """The token a tab presents to become operator; None draws a fresh one and prints it."""
    profile_dir: Path | None = None
    """Where operator profiles live; None means ``~/.config/gulim/profiles``."""
    operator_silence_s: float = 1.0
    """An operator tab that does not answer the heartbeat for this long [s] engages the e-stop."""
    heartbeat_period_s: float = 0.25
    """How often [s] the console asks the operator's tab for a heartbeat."""
    plot_hz: float = 4.0
    """Chart refresh rate [Hz]."""
    settings_period_s: float = 1.0
    """While an operator holds the lease, their settings are re-sent this often [s], so an
    engine that (re)starts later still gets them; the e-stop, while engaged, too."""
    pace_tabs: bool = True
    """Space each tab's scene updates by its measured responsiveness (``pacing``), so a tab
    on a weak PC keeps its main thread free for the EMERGENCY STOP; False: every tab at
    ``scene_hz``."""
    pace_max_s: float = 1.0
    """Widest spacing of a slow tab's scene updates [s]."""
    probe_period_s: float = 0.5
    """How often [s] each tab's responsiveness is probed (a round trip through its page)."""
    lease_period_s: float = 0.1
    """While a tab holds control, the operator lease is announced this often [s]; the engine
    halts the arms when it hears none for 250 ms."""
    allow_share_url: bool = False
    """Let the operator (the lease holder, no other tab) open viser's public share link, a
    tunnel through share.viser.studio that anyone with the URL can use. Off: refused for all."""

    def __post_init__(self) -> None:
        if not 0 < self.port < 65536:
            raise ConfigError(f"console port {self.port} is not in 1..65535")
        if self.scene_hz <= 0 or self.panel_hz <= 0 or self.status_period_s <= 0:
            raise ConfigError("console rates must be positive")
        if self.operator_silence_s <= 0 or self.heartbeat_period_s <= 0 or self.plot_hz <= 0:
            raise ConfigError("console heartbeat, silence and plot rates must be positive")
        if self.pace_max_s <= 0 or self.probe_period_s <= 0:
            raise ConfigError("console pace_max_s and probe_period_s must be positive")
        if not 0 < self.lease_period_s <= 0.2:
            raise ConfigError("console lease_period_s must be in (0, 0.2] s (engine waits 0.25)")
        if self.operator_token is not None and len(self.operator_token.strip()) < 12:
            raise ConfigError("the operator token needs at least 12 characters")
        if len(self.operator_offset_m) != 3:
            raise ConfigError("operator_offset_m needs three values (x, y, z) [m]")


class _Rate:
    """Deadline-based pacing: ticks stay on a fixed grid instead of drifting by the work."""

    def __init__(self, hz: float) -> None:
        self._period_s = 1.0 / hz
        self._next_s = time.monotonic()

    def sleep(self, stop: threading.Event) -> bool:
        """Wait for the next tick; False once ``stop`` is set."""
        self._next_s += self._period_s
        delay_s = self._next_s - time.monotonic()
        if delay_s <= 0.0:
            # Behind schedule: skip the missed ticks rather than bursting to catch up.
            self._next_s = time.monotonic()
            return not stop.is_set()
        return not stop.wait(delay_s)


def check_port_free(host: str, port: int) -> None:
    """Raise ConfigError unless ``host:port`` can be bound now.

    viser silently moves to the next free port when the one asked for is busy; a console
    that supervisors cannot find is worse than one that refuses to start.
    """
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise ConfigError(f"console host {host!r} does not resolve: {exc}") from exc
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        # Same option asyncio (and so viser) binds with, so TIME_WAIT leftovers don't count.
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(addr)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise ConfigError(
                    f"port {port} on {host} is already in use; pass --port N"
                ) from exc
            raise ConfigError(f"cannot listen on {host}:{port}: {exc.strerror}") from exc


def _resolve_urdf(cfg: ConsoleConfig) -> Path:
    return Path(cfg.urdf) if cfg.urdf is not None else urdf_path()


class _Scene:
    """Everything in the 3D view, redrawn only when a newer message arrived."""

    def __init__(self, server: viser.ViserServer, cfg: ConsoleConfig, urdf: Path) -> None:
        self._server = server
        server.scene.set_up_direction("+z")
        server.scene.add_grid(
            "/ground",
            width=3.0,
            height=3.0,
            cell_size=0.1,
            section_size=0.5,
            position=(0.2, -0.6, 0.0),
        )
        _, oy, oz = cfg.operator_offset_m
        # In front of the pair, both facing the viewer, aimed a little to their left (+Y)
        # so they sit in the part of the page the status panel does not cover.
        mid_y, mid_z = 0.5 * oy, 0.5 * oz
        # A narrower lens than three.js' 75° keeps the operator's limbs undistorted.
        server.initial_camera.fov = np.radians(45.0)
        server.initial_camera.position = (4.2, mid_y + 0.5, 2.0 + mid_z)
        server.initial_camera.look_at = (0.1, mid_y + 0.45, 0.72 + mid_z)
        self.robot = RobotView(server, urdf)
        self.operator = OperatorView(server, cfg.operator_offset_m)
        self.targets = TargetView(server)
        self.workcell = WorkcellView(server)
        self._drawn = (0, 0, 0)
        self.draw_errors = 0
        self.draws = 0
        """Redraws done (one per loop pass with something new to show)."""

    def draw(self, snap: BusSnapshot) -> None:
        counts = (snap.robot.count, snap.skeleton.count, snap.engine.count)
        if counts == self._drawn:
            return
        self.draws += 1
        with self._server.atomic():
            if snap.robot.count != self._drawn[0] and snap.robot.msg is not None:
                self._guard("robot state", self.robot.update, snap.robot.msg)
                self._guard("block pose", self.workcell.update, snap.robot.msg)
            if snap.skeleton.count != self._drawn[1] and snap.skeleton.msg is not None:
                self._guard("skeleton frame", self.operator.update, snap.skeleton.msg)
            if snap.engine.count != self._drawn[2] and snap.engine.msg is not None:
                self._guard("engine status", self.targets.update, snap.engine.msg)
        self._drawn = counts

    def _guard(self, what: str, fn: Callable[[_Msg], None], msg: _Msg) -> None:
        # A message that decodes but cannot be drawn (wrong lengths, zero quaternion) is
        # dropped with its reason; the next one is drawn as usual.
        try:
            fn(msg)
        except (ValueError, IndexError) as exc:
            self.draw_errors += 1
            if self.draw_errors <= _LOG_FIRST_DRAW_ERRORS or self.draw_errors % 1000 == 0:
                log.warning("cannot draw %s #%d: %s", what, self.draw_errors, exc)


class ConsoleApp:
    """The console: scene, shared panels, per-client roles, and the three things it publishes.

    Construct it, then ``serve(stop)``; ``close()`` always. Tests reach ``lease``,
    ``operator_controls()`` and ``refused`` to check what a crafted message achieved.
    """

    def __init__(self, session: zenoh.Session, cfg: ConsoleConfig) -> None:
        check_port_free(cfg.host, cfg.port)
        self.cfg = cfg
        self._session = session
        self._urdf = _resolve_urdf(cfg)
        self.token = cfg.operator_token.strip() if cfg.operator_token else new_token()
        self.lease = ControlLease(self.token)
        self.store = ProfileStore(cfg.profile_dir or default_profile_dir())
        self.refused = 0
        """Operator actions refused because the calling client did not hold the lease."""
        self._lock = threading.RLock()
        self._views: dict[int, SupervisorView | OperatorControls] = {}
        # The last e-stop this console published or heard, only to repeat an engaged one for
        # stages that start later; what tabs show is the robot side's (``robot_estop``).
        self._estop_engaged = False
        self._estop_source = ""
        self._estop_reason = ""
        self._estop_seq = 0
        self._lease_seq = 0
        self._lease_held = False
        self._closed = threading.Event()
        self.console_id = f"{socket.gethostname()}:{cfg.port} pid {os.getpid()}"
        self._settings_seq = 0
        self._replay_seq = 0
        self._event_seq = 0
        self._estop_sub: zenoh.Subscriber | None = None
        self._publishers: list[zenoh.Publisher] = []
        self.bus = BusView()
        self.server = viser.ViserServer(host=cfg.host, port=cfg.port, verbose=False)
        try:
            # Before anything else: every frame a tab sends passes the guard (wire_guard.py).
            self.wire = wire_guard.install(
                self.server,
                allow_share=lambda cid: cfg.allow_share_url and self.lease.is_holder(cid),
            )
            self.pacer = TabPacer(
                PacingConfig(min_interval_s=1.0 / cfg.scene_hz, max_interval_s=cfg.pace_max_s)
            )
            if cfg.pace_tabs:
                self.pacer.install(self.server)
            if self.server.get_port() != cfg.port:
                # Lost a race for the port between the check and viser's bind.
                raise ConfigError(f"port {cfg.port} on {cfg.host} is already in use; pass --port N")
            self.scene = _Scene(self.server, cfg, self._urdf)
            self.panels = StatusPanels(self.server, logo_data_uri())
            self.replay_banner = replay_panel.ReplayBanner(self.server, order=0.5)
            self.plots = SignalPlots(self.server, order=30.0)
            self.camera = CameraPanel(self.server, order=25.0)
            self.history = SignalHistory()
            self.bus.subscribe(session)
            self._pub_status = self._publisher(keys.CONSOLE_STATUS)
            self._pub_settings = self._publisher(keys.CONFIG_TELEOP)
            self._pub_replay = self._publisher(keys.REPLAY_CONTROL)
            self._pub_event = self._publisher(
                keys.CONSOLE_EVENT, congestion_control=zenoh.CongestionControl.BLOCK
            )
            # The e-stop must not be dropped under congestion, and goes ahead of bulk data.
            self._pub_estop = self._publisher(
                keys.CONTROL_ESTOP,
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.REAL_TIME,
                express=True,
            )
            # The engine's deadman: ahead of bulk data; a dropped one only halts sooner.
            self._pub_lease = self._publisher(
                keys.CONTROL_LEASE, priority=zenoh.Priority.REAL_TIME, express=True
            )
            self._estop_sub = session.declare_subscriber(keys.CONTROL_ESTOP, self._on_estop)
        except ModelError:
            log.error("console cannot show the robot model %s", self._urdf)
            self.close()
            raise
        except BaseException:
            self.close()
            raise
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        # viser listens from its constructor on: a tab that connected while the robot model
        # loaded would otherwise never get its role (no take-control form).
        for client in list(self.server.get_clients().values()):
            self._on_connect(client)

    def _publisher(self, key: str, **kwargs: object) -> zenoh.Publisher:
        pub = self._session.declare_publisher(key, **kwargs)  # type: ignore[arg-type]
        self._publishers.append(pub)
        return pub

    # -- roles -------------------------------------------------------------------------

    def event(self, kind: str, client_id: int | None, operator: str = "", detail: str = "") -> None:
        """Publish one ``ConsoleEvent`` (the audit trail the session recording keeps)."""
        with self._lock:
            self._event_seq += 1
            msg = ConsoleEvent(
                self._event_seq,
                time.time_ns(),
                kind,
                -1 if client_id is None else client_id,
                operator,
                detail,
            )
        try:
            self._pub_event.put(messages.encode(msg))
        except zenoh.ZError as exc:  # a tab leaving while the console closes
            log.debug("console event %s not published: %s", kind, exc)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        holder = self.lease.holder
        with self._lock:
            if client.client_id in self._views:
                return  # met both at start-up and by the callback
            self._views[client.client_id] = SupervisorView(
                client, self, holder.operator if holder else None
            )
        if self.cfg.pace_tabs:
            threading.Thread(
                target=self._probe, args=(client,), name="console-probe", daemon=True
            ).start()
        self.event("connect", client.client_id)

    def _probe(self, client: viser.ClientHandle) -> None:
        """Measure one tab's responsiveness until it leaves (``pacing``)."""
        cfg = self.cfg
        timeout_s = 2.0 * cfg.pace_max_s
        try:
            notice = SlowTabNotice(client, order=2.2)
        except RuntimeError:
            return  # left at once
        while client.client_id in self.server.get_clients() and not self._closed.is_set():
            t0 = time.monotonic()
            try:
                # Through the tab's main thread: answered after what the page is busy with.
                client.local_storage.get_item("gulim.probe", timeout=timeout_s)
                self.pacer.report(client.client_id, time.monotonic() - t0)
            except TimeoutError:
                self.pacer.report(client.client_id, timeout_s)
            except RuntimeError:
                break  # disconnected
            try:
                notice.update(self.pacer.rtt_s(client.client_id))
            except Exception as exc:  # the tab left between the probe and the notice
                log.debug("notice of client %d: %s", client.client_id, exc)
            self._closed.wait(cfg.probe_period_s)
        self.pacer.forget(client.client_id)

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        self.event("disconnect", client.client_id)
        with self._lock:
            self._views.pop(client.client_id, None)
        dropped = self.lease.forget(client.client_id)
        if dropped is not None:
            self._lost_operator(dropped.operator, "operator tab closed")

    def claim(self, client_id: int | None, token: str, operator: str) -> str:
        """Make ``client_id`` the operator if ``token`` is right; '' on success, else why not."""
        if client_id is None:
            return "not a browser tab"
        name = operator_name(operator)
        source = client_address(self.server.get_clients().get(client_id))
        result = self.lease.claim(client_id, token, name, source=source)
        if not result.granted:
            log.warning("client %d: control refused (%s)", client_id, result.reason)
            self.event("claim_refused", client_id, name, result.reason)
            return result.reason
        client = self.server.get_clients().get(client_id)
        if client is None:  # closed its tab between clicking and now
            self.lease.forget(client_id)
            return "disconnected"
        profile = self.store.load(name)
        with self._lock:
            if result.previous is not None:
                self._demote(result.previous.client_id, f"control taken over by {name}")
            old = self._views.pop(client_id, None)
            if old is not None:
                old.remove()
            self._views[client_id] = OperatorControls(
                client, self, name, profile, self.estop.engaged
            )
            self._refresh_banners()
        log.info("client %d is now the operator (%s, %s)", client_id, name, result.reason)
        if result.previous is not None:
            self.event("takeover", client_id, name, f"from {result.previous.operator}")
        else:
            self.event("claim", client_id, name)
        self._publish_settings(name, profile)
        self._announce_lease()
        return ""

    def _demote(self, client_id: int, why: str) -> None:
        """Turn an operator's tab back into a supervisor's (lock held)."""
        view = self._views.pop(client_id, None)
        if view is not None:
            view.remove()
        client = self.server.get_clients().get(client_id)
        if client is not None:
            holder = self.lease.holder
            sup = SupervisorView(client, self, holder.operator if holder else None)
            self._views[client_id] = sup
            client.add_notification("Control handed over", why, auto_close_seconds=8.0)

    def _refresh_banners(self) -> None:
        holder = self.lease.holder
        for view in self._views.values():
            if isinstance(view, SupervisorView):
                view.set_operator(holder.operator if holder else None)

    def release(self, client_id: int | None) -> None:
        """The operator hands control back; with nobody operating, the robot is halted."""
        dropped = self.lease.release(client_id) if client_id is not None else None
        if dropped is None or client_id is None:
            self._refuse(client_id, "release")
            return
        self.event("release", client_id, dropped.operator)
        with self._lock:
            self._demote(client_id, "you released control")
            self._refresh_banners()
        self._lost_operator(dropped.operator, "operator released control")

    def _lost_operator(self, operator: str, reason: str) -> None:
        log.warning("operator %s lost: %s; engaging the e-stop", operator, reason)
        self.event("operator_lost", None, operator, reason)
        self._announce_lease(reason)
        self._publish_estop(True, f"console:{operator}", reason)
        with self._lock:
            self._refresh_banners()

    def _refuse(self, client_id: int | None, what: str) -> None:
        with self._lock:
            self.refused += 1
            n = self.refused
        if n <= 10 or n % 1000 == 0:
            log.warning("refused %s from client %s: not the operator (#%d)", what, client_id, n)
            self.event("refused", client_id, "", f"{what} (#{n})")

    def operator_controls(self) -> OperatorControls | None:
        """The current operator's widgets, if any."""
        holder = self.lease.holder
        if holder is None:
            return None
        with self._lock:
            view = self._views.get(holder.client_id)
        return view if isinstance(view, OperatorControls) else None

    # -- operator actions (every one checks the lease) -----------------------------------

    def apply_profile(self, client_id: int | None, profile: OperatorProfile) -> None:
        holder = self.lease.holder
        if holder is None or holder.client_id != client_id:
            self._refuse(client_id, "settings")
            return
        self.store.save(holder.operator, profile)
        self._publish_settings(holder.operator, profile)
        self.event(
            "settings",
            client_id,
            holder.operator,
            f"tz_ind {profile.tz_ind:.2f} tz_mid {profile.tz_mid:.2f} hysteresis "
            f"{profile.hysteresis:.2f} dwell {profile.dwell_s:.2f} s force r "
            f"{profile.gripper_force_n_right:.1f} N l {profile.gripper_force_n_left:.1f} N "
            f"mode {profile.mode} elbow_follow {profile.elbow_follow}",
        )

    def engage_estop(self, client_id: int | None) -> None:
        holder = self.lease.holder
        if holder is None or holder.client_id != client_id:
            self._refuse(client_id, "e-stop")
            return
        self.event("estop", client_id, holder.operator, "pressed")
        self._publish_estop(True, f"console:{holder.operator}", "e-stop pressed by the operator")

    def rearm(self, client_id: int | None) -> None:
        holder = self.lease.holder
        if holder is None or holder.client_id != client_id:
            self._refuse(client_id, "re-arm")
            return
        # Checked here, not trusted to the page: a click on a disabled button is only a
        # message, and this console's memory may be older than the robot's state.
        state = self.estop
        controls = self.operator_controls()
        why = ""
        if not state.known:
            why = "the robot's e-stop state is unknown (no robot state or engine status)"
        elif not state.engaged:
            why = "the robot is not in e-stop"
        elif controls is None or controls.rearm.disabled:
            why = "the Re-arm button is disabled"
        if why:
            with self._lock:
                self.refused += 1
            log.warning("refused re-arm from client %s: %s", client_id, why)
            self.event("refused", client_id, holder.operator, f"re-arm: {why}")
            return
        self.event("rearm", client_id, holder.operator)
        self._publish_estop(False, f"console:{holder.operator}", "re-armed by the operator")

    def replay_control(
        self, client_id: int | None, playing: bool, speed: float, seek_s: float | None
    ) -> None:
        holder = self.lease.holder
        if holder is None or holder.client_id != client_id:
            self._refuse(client_id, "replay control")
            return
        with self._lock:
            self._replay_seq += 1
            msg = ReplayControl(self._replay_seq, playing, speed, seek_s)
        self._pub_replay.put(messages.encode(msg))
        seek = f" seek {seek_s:.1f} s" if seek_s is not None else ""
        self.event(
            "replay_control",
            client_id,
            holder.operator,
            f"{'play' if playing else 'pause'} {speed:g}x{seek}",
        )

    # -- bus -------------------------------------------------------------------------

    def _publish_settings(self, operator: str, profile: OperatorProfile) -> None:
        with self._lock:
            self._settings_seq += 1
            seq = self._settings_seq
        msg = TeleopSettings(
            seq=seq,
            tz_ind=profile.tz_ind,
            tz_mid=profile.tz_mid,
            hysteresis=profile.hysteresis,
            dwell_s=profile.dwell_s,
            gripper_force_n_right=profile.gripper_force_n_right,
            gripper_force_n_left=profile.gripper_force_n_left,
            mode=profile.mode,
            source=f"console:{operator}",
            elbow_follow=profile.elbow_follow,
        )
        self._pub_settings.put(messages.encode(msg))

    def _publish_estop(self, engaged: bool, source: str, reason: str) -> None:
        with self._lock:
            self._estop_seq += 1
            msg = EStop(
                seq=self._estop_seq,
                t_ns=time.time_ns(),
                engaged=engaged,
                source=source,
                reason=reason,
            )
            self._set_estop(engaged, source, reason)
        self._pub_estop.put(messages.encode(msg))

    def _on_estop(self, sample: zenoh.Sample) -> None:
        try:
            msg = messages.decode(sample.payload.to_bytes(), EStop)
        except Exception as exc:  # a bad payload is logged, never raised into Zenoh
            log.warning("dropped bad e-stop payload: %s", exc)
            return
        with self._lock:
            if (msg.engaged, msg.source, msg.reason) != (
                self._estop_engaged,
                self._estop_source,
                self._estop_reason,
            ):
                self._set_estop(msg.engaged, msg.source, msg.reason)

    def _set_estop(self, engaged: bool, source: str, reason: str) -> None:
        """Record the e-stop last published or heard (lock held), for the repeats."""
        self._estop_engaged, self._estop_source, self._estop_reason = engaged, source, reason

    @property
    def estop(self) -> robot_estop.RobotEStop:
        """The robot side's e-stop state (bridge and engine reports), as every tab shows it."""
        return robot_estop.read(self.bus.snapshot(), time.monotonic())

    def _show_estop(self, state: robot_estop.RobotEStop) -> None:
        """The operator's Re-arm button: enabled only while the robot side is in e-stop."""
        controls = self.operator_controls()
        if controls is not None:
            controls.set_estop(state.known and state.engaged)

    # -- the operator lease (the engine's deadman) ----------------------------------------

    def _announce_lease(self, ended: str = "") -> None:
        """Publish the lease: held while a tab holds control; once ``held=False`` after."""
        holder = self.lease.holder
        with self._lock:
            if holder is None and not self._lease_held:
                return  # nobody held it: silence already means "no operator"
            self._lease_held = holder is not None
            self._lease_seq += 1
            msg = OperatorLease(
                seq=self._lease_seq,
                t_ns=time.time_ns(),
                held=holder is not None,
                operator=holder.operator if holder else "",
                console=self.console_id,
                reason="" if holder else (ended or "control released"),
            )
        self._pub_lease.put(messages.encode(msg))

    def _lease_loop(self, stop: threading.Event) -> None:
        """Announce the lease every ``lease_period_s`` on its own thread, so a slow scene
        loop cannot let it lapse, while the process itself stopping does."""
        period = self.cfg.lease_period_s
        next_s = time.monotonic()
        while not stop.is_set():
            self._announce_lease()
            next_s += period
            delay = next_s - time.monotonic()
            if delay <= 0:
                next_s = time.monotonic()
                delay = 0.0
            stop.wait(delay)

    # -- loops -------------------------------------------------------------------------

    def _watchdog(self, stop: threading.Event) -> None:
        """Ask the operator's tab for a heartbeat; silence beyond the limit halts the robot."""
        cfg = self.cfg
        while not stop.wait(cfg.heartbeat_period_s):
            holder = self.lease.holder
            if holder is None:
                continue
            client = self.server.get_clients().get(holder.client_id)
            if client is None:
                continue  # the disconnect callback handles it
            try:
                # A round trip through the tab's main thread: a frozen or backgrounded-
                # and-killed tab stops answering even though its socket is still open.
                client.local_storage.get_item("gulim.heartbeat", timeout=cfg.operator_silence_s)
            except TimeoutError:
                if self.lease.release(holder.client_id) is not None:
                    with self._lock:
                        self._demote(holder.client_id, "your tab went silent")
                    self._lost_operator(
                        holder.operator, f"operator tab silent > {cfg.operator_silence_s:.1f} s"
                    )
            except RuntimeError as exc:
                log.debug("heartbeat of client %d: %s", holder.client_id, exc)

    def serve(self, stop: threading.Event) -> None:
        """Run the scene, panel and presence loop until ``stop`` is set."""
        cfg = self.cfg
        print(
            f"gulim console: http://{cfg.host}:{self.server.get_port()}/  operator token: "
            f"{self.token}  (enter it under 'Take control' to become the operator)",
            file=sys.stderr,
            flush=True,
        )
        watchdog = threading.Thread(
            target=self._watchdog, args=(stop,), name="console-heartbeat", daemon=True
        )
        lease = threading.Thread(
            target=self._lease_loop, args=(stop,), name="console-lease", daemon=True
        )
        watchdog.start()
        lease.start()
        try:
            self._loop(stop)
        finally:
            stop.set()
            lease.join(timeout=1.0)
            watchdog.join(timeout=2.0 + cfg.operator_silence_s)
            # A console shutting down ends its lease now, not 250 ms of silence later.
            if self.lease.holder is not None:
                self.lease.forget(self.lease.holder.client_id)
                self._announce_lease("console stopped")

    def _loop(self, stop: threading.Event) -> None:
        cfg = self.cfg
        server = self.server
        rate = _Rate(cfg.scene_hz)
        next_panel_s = next_status_s = next_plot_s = next_repeat_s = time.monotonic()
        seq = 0
        while True:
            now_s = time.monotonic()
            snap = self.bus.snapshot()
            viewers = len(server.get_clients())
            if snap.engine.msg is not None and snap.engine.t_rx_s is not None:
                self.history.add(snap.engine.t_rx_s, snap.engine.msg, snap.robot.msg)
            # Nobody watching: keep the history for the plots, draw nothing. The first
            # pass after a tab connects draws the newest of everything.
            if viewers:
                self.scene.draw(snap)
            if viewers and now_s >= next_panel_s:
                next_panel_s = now_s + 1.0 / cfg.panel_hz
                estop = robot_estop.read(snap, now_s)
                self._show_estop(estop)
                self.panels.update(snap, now_s, viewers, self.scene.draw_errors, estop)
                replay = replay_panel.active(snap.replay, now_s)
                self.replay_banner.update(replay)
                controls = self.operator_controls()
                if controls is not None:
                    controls.set_replay(replay)
            if viewers and now_s >= next_plot_s:
                next_plot_s = now_s + 1.0 / cfg.plot_hz
                self.plots.update(self.history, now_s)
                if snap.camera.msg is not None:
                    self.camera.update(snap.camera.msg, snap.camera.count)
            if now_s >= next_repeat_s:
                next_repeat_s = now_s + cfg.settings_period_s
                self._repeat_latched()
            if now_s >= next_status_s:
                next_status_s += cfg.status_period_s
                if next_status_s < now_s:
                    next_status_s = now_s + cfg.status_period_s
                status = ConsoleStatus(seq=seq, t_ns=time.time_ns(), clients=viewers)
                self._pub_status.put(messages.encode(status))
                seq += 1
            if not rate.sleep(stop):
                return

    def _repeat_latched(self) -> None:
        # Zenoh puts are not stored: a stage that (re)starts later would never hear the
        # operator's settings or an engaged e-stop. A re-arm is never repeated, so the
        # console cannot cancel an e-stop someone else engaged.
        controls = self.operator_controls()
        holder = self.lease.holder
        if controls is not None and holder is not None:
            self._publish_settings(holder.operator, controls.profile)
        with self._lock:
            engaged, source, reason = self._estop_engaged, self._estop_source, self._estop_reason
        if engaged:
            with self._lock:
                self._estop_seq += 1
                msg = EStop(self._estop_seq, time.time_ns(), True, source, reason)
            self._pub_estop.put(messages.encode(msg))

    def close(self) -> None:
        """Undeclare everything and stop the server; safe to call twice."""
        self._closed.set()
        self.bus.close()
        for item in [self._estop_sub, *self._publishers]:
            if item is None:
                continue
            try:
                item.undeclare()
            except Exception as exc:  # session already closed by the caller
                log.debug("undeclare %s: %s", item, exc)
        self._estop_sub = None
        self._publishers = []
        server = getattr(self, "server", None)
        if server is not None:
            server.stop()
            self.server = None  # type: ignore[assignment]


def run_console(session: zenoh.Session, cfg: ConsoleConfig, stop: threading.Event) -> None:
    """Serve the console on ``cfg.host:cfg.port`` until ``stop`` is set.

    Args:
        session: an open Zenoh session; the console subscribes to capture frames, robot
            state, engine status and e-stop, and publishes ``ConsoleStatus``,
            ``TeleopSettings`` and ``EStop`` on it.
        cfg: where to listen and how to draw.
        stop: set it from any thread to shut the console down.

    Raises:
        ConfigError: the port is taken (viser would otherwise pick another one).
        ModelError: the robot model cannot be loaded.
    """
    app = ConsoleApp(session, cfg)
    try:
        app.serve(stop)
    finally:
        app.close()
