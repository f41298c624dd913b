"""``--remap`` re-runs the engine on recorded capture: same mapping reproduces, DMM differs.

A real session is recorded first (synthetic operator → GuLiM engine → MuJoCo bridge, all on
loopback Zenoh, one pick-and-place with a re-index). It is then replayed
twice with the recorded engine and robot left out: once through a fresh GuLiM engine, once
through DMM, each driving a fresh simulation.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from gulim_console.bus import keys
from gulim_console.bus.session import BusConfig, open_session
from gulim_console.sessions import remap, replay
from tests.buslib import free_port
from tests.simloop import engine_on_sim

CYCLE_S = 8.0
"""The synthetic pick-and-place, shortened: reach, grasp, move, release, re-index, move back."""
RECORD_S = 7.0


def _record_real_session(path: Path) -> None:
    from gulim_console.capture.source import SyntheticSource
    from gulim_console.capture.synthetic import SyntheticOperatorConfig
    from gulim_console.stages.capture import run_capture
    from gulim_console.stages.record import run_record

    with engine_on_sim() as rig:
        rig.start("record", lambda s: run_record(rig.bus, path, "remap-test", s))
        time.sleep(1.0)  # engine waiting on the robot, recorder subscribed
        source = SyntheticSource(SyntheticOperatorConfig(cycle_s=CYCLE_S, transition_s=0.2))
        rig.start("capture", lambda s: run_capture(rig.bus, source, s))
        time.sleep(RECORD_S)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("remap") / "session.mcap"
    _record_real_session(path)
    return path


def _remap_once(path: Path, mode: str) -> tuple[tuple[remap.ArmComparison, ...], int]:
    session = open_session(BusConfig(listen=(f"tcp/127.0.0.1:{free_port()}",)))
    try:
        samples, _, _ = replay.load(path, skip_keys=remap.SKIP_KEYS)
        assert {s.key for s in samples} & {keys.ENGINE_TARGETS, keys.ROBOT_STATE} == set()
        assert any(s.key == keys.CAPTURE_FRAME for s in samples)
        player = replay.Replayer(session, samples)
        with remap.Remap(session, mode, lambda: player.position_s) as rerun:
            assert rerun.wait_ready()
            player.run(threading.Event())
            stale_halts = rerun.stale_halts  # before the end of the replay starves it too
            assert not rerun.errors
            arms = remap.compare(remap.recorded_path(path, player.t0_ns), rerun.path())
            return arms, stale_halts
    finally:
        session.close()


def _remap(path: Path, mode: str) -> tuple[remap.ArmComparison, remap.ArmComparison]:
    """The comparison of a re-run that kept time.

    A re-run whose replay fell behind (the machine busy elsewhere) halts for stale input
    and waits for the next clutch engage: that run is starved, not wrong, and says so
    (``stale_halts``). It is run again, up to three times in all.
    """
    for _ in range(3):
        (right, left), stale_halts = _remap_once(path, mode)
        if stale_halts == 0:
            return right, left
    raise AssertionError(f"every re-run was starved of capture ({stale_halts} stale halts)")


@pytest.mark.e2e
def test_remapping_with_the_recorded_mapping_reproduces_the_robot_path(recorded: Path) -> None:
    right, left = _remap(recorded, "gulim")
    assert right.samples > 200 and left.samples > 200
    # The robot really moved in the recording, and the re-run followed it closely.
    assert right.recorded_path_m > 0.10
    assert right.rms_m < 0.01 and left.rms_m < 0.01, (right, left)
    assert abs(right.remapped_path_m - right.recorded_path_m) < 0.25 * right.recorded_path_m


@pytest.mark.e2e
def test_remapping_with_dmm_moves_the_robot_differently_on_the_same_motion(
    recorded: Path,
) -> None:
    right, _ = _remap(recorded, "dmm")
    assert right.samples > 200
    # Until the first re-index both mappings agree (DMM's fixed transform is GuLiM's first
    # offset); after it DMM takes the gripper back with the hand, GuLiM does not. Over
    # runs: max 69-83 mm, final 40-62 mm (where the 7 s recording ends in the slew back
    # varies with the machine's load), rms 18-23 mm, against rms < 10 mm for the same
    # mapping re-run (the test above).
    assert right.max_m > 0.05 and right.final_m > 0.03 and right.rms_m > 0.012, right
    text = remap.summary("dmm", (right, right))
    assert "rms" in text and "mm" in text


def test_compare_lines_paths_up_on_time_and_reports_no_overlap() -> None:
    t = np.linspace(0.0, 1.0, 11)
    line = np.stack([t, 0 * t, 0 * t], axis=1)
    rec = remap.TcpPath(t, line, line)
    shifted = remap.TcpPath(t, line + np.array([0.0, 0.01, 0.0]), line)
    right, left = remap.compare(rec, shifted)
    assert right.rms_m == pytest.approx(0.01) and left.rms_m == pytest.approx(0.0)
    assert right.recorded_path_m == pytest.approx(1.0)
    later = remap.TcpPath(t + 5.0, line, line)
    right, _ = remap.compare(rec, later)
    assert right.samples == 0 and "no common time" in remap.summary("gulim", (right, right))
