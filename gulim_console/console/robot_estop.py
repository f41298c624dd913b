"""The e-stop state as the robot side reports it, not as the console remembers it.

A console that restarts, or a second console, knows nothing of an e-stop engaged before it
started. The truth is on the bus: the bridge reports ``RobotState.status == "estop"`` (it
refuses every target until re-armed) and the engine ``EngineStatus.estop_engaged``. Every
tab's banner and the operator's Re-arm button follow this reading, and a re-arm is accepted
only while it says engaged.
"""

from __future__ import annotations

from typing import NamedTuple

from gulim_console.console.bus_view import BusSnapshot

FRESH_S = 1.0
"""A robot state or engine status older than this [s] says nothing about the e-stop now."""


class RobotEStop(NamedTuple):
    """The robot side's e-stop state."""

    known: bool
    """A fresh robot state or engine status was heard."""
    engaged: bool
    """The bridge or the engine is in e-stop (False when not ``known``)."""
    source: str
    reason: str
    where: tuple[str, ...]
    """Which stages report it engaged ("bridge", "engine")."""


def read(snap: BusSnapshot, now_s: float, fresh_s: float = FRESH_S) -> RobotEStop:
    """The e-stop state from the newest robot state and engine status in ``snap``.

    Args:
        snap: the console's bus snapshot.
        now_s: monotonic clock [s], the clock of ``Latest.t_rx_s``.
        fresh_s: messages older than this are ignored [s].
    """
    known = False
    where: list[str] = []
    source = reason = ""
    robot, engine = snap.robot, snap.engine
    if robot.msg is not None and robot.t_rx_s is not None and now_s - robot.t_rx_s <= fresh_s:
        known = True
        if robot.msg.status == "estop":
            where.append("bridge")
            source, reason = robot.msg.estop_source, robot.msg.estop_reason
    if engine.msg is not None and engine.t_rx_s is not None and now_s - engine.t_rx_s <= fresh_s:
        known = True
        if engine.msg.estop_engaged:
            where.append("engine")
            if not source:
                source, reason = engine.msg.estop_source, engine.msg.estop_reason
    return RobotEStop(known, bool(where), source, reason, tuple(where))
