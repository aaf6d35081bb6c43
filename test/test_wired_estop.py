"""The wired e-stop and the drivers' fault output, end to end: the firmware ELF in simavr with
the e-stop loop and the fault output modelled at their pins (firmware/sim/sim_inputs.c), and the
host (SerialBackend + BaseDriver) in lock-step over a real pty (docs/serial-protocol.md §6.10).

"Drive off" is what the harness reads on the motor outputs: the enable pin (PA3) not driven high,
or no wheel with a PWM compare value above zero; the harness times it to the microsecond from the
edge of the e-stop pin.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_serial_driver import _close_loops, make_loop  # noqa: F401 (an autouse fixture)

from omni_base.drivers import protocol as p
from omni_base.drivers.base_driver import WARN
from omni_base.drivers.firmware_files import (
    REPO_ROOT,
    SimavrUnavailableError,
    locate_firmware,
    locate_harness,
)

COMMAND = (8.0, -6.0, 4.0)
CUT_BOUND_S = 1e-3  # edge -> drive off, board time


@pytest.fixture
def fw(tmp_path: Path):
    return make_loop(tmp_path, "firmware")


def moving(lp) -> bool:
    return any(lp.board.model.enabled) and any(d > 0.0 for d in lp.board.model.duty)


def test_opening_the_loop_cuts_the_drive_within_a_millisecond(fw) -> None:
    fw.connect()
    fw.run(0.3, COMMAND)
    # Open it at phases spread over a control tick (4 ms) and the 1 ms schedule.
    for phase_s in (0.0, 0.00037, 0.0011, 0.0023, 0.0039):
        assert moving(fw), fw.board.model
        fw.board.step(fw.t_s + phase_s)
        fw.board.open_estop_loop()
        fw.board.step(fw.t_s + phase_s + 0.002)  # 2 ms on: the cut is long done
        cut_s = fw.board.estop_cut_latency_s
        assert cut_s is not None and 0.0 <= cut_s < CUT_BOUND_S, cut_s
        fw.run(0.05, COMMAND)  # the host keeps commanding: nothing comes back on
        assert not moving(fw)
        assert fw.board.fault_flags & p.Fault.ESTOP
        assert fw.board.targets_rad_s == (0.0, 0.0, 0.0)
        # closed, then cleared by the host: it moves again (next phase)
        fw.board.close_estop_loop()
        fw.run(0.02, COMMAND)
        assert fw.driver.set_estop(False) is None
        fw.run(0.1)
        fw.run(0.1, COMMAND)
        assert fw.board.targets_rad_s == COMMAND


def test_closing_the_loop_never_restarts_until_the_host_clears(fw) -> None:
    fw.connect()
    fw.run(0.3, COMMAND)
    assert not fw.driver.estop_engaged
    fw.board.open_estop_loop()
    fw.run(0.05, COMMAND)
    assert fw.driver.estop_engaged
    assert fw.driver.output_wheel_speeds == (0.0, 0.0, 0.0)
    diag = fw.driver.diagnostics(fw.t_s)
    assert diag.level == WARN and "wired e-stop: loop open" in diag.message
    assert diag.values["wired_estop"] == "latched, loop open"
    assert "ESTOP" in diag.values["board_faults_now"].split()
    # releasing while the loop is open: refused, it stays stopped
    problem = fw.driver.set_estop(False)
    assert problem is not None and "open" in problem
    fw.board.close_estop_loop()
    fw.run(0.5, COMMAND)  # closed for half a second, the controller still commanding
    assert not moving(fw)
    assert fw.board.targets_rad_s == (0.0, 0.0, 0.0)
    assert fw.driver.estop_engaged
    assert max(abs(w) for w in fw.board.wheel_speeds_rad_s) < 0.1  # coasted down
    diag = fw.driver.diagnostics(fw.t_s)
    assert "loop closed, release" in diag.message
    assert diag.values["wired_estop"] == "latched, loop closed"
    # the host clears it: the board takes a HELLO, estop_state turns false
    assert fw.driver.set_estop(False) is None
    fw.run(0.2)
    assert not fw.driver.estop_engaged
    assert not fw.board.fault_flags & p.Fault.ESTOP
    assert fw.driver.diagnostics(fw.t_s).values["wired_estop"] == "clear, loop closed"
    fw.run(0.05)  # no fresh command since the release: still nothing moves
    assert fw.board.targets_rad_s == (0.0, 0.0, 0.0)
    fw.run(0.1, COMMAND)
    assert fw.board.targets_rad_s == COMMAND
    assert moving(fw)


def test_a_bouncing_contact_does_not_restart(fw) -> None:
    fw.connect()
    fw.run(0.3, COMMAND)
    t = fw.t_s
    # open / closed / open / closed, 40 us to 2 ms apart (contact bounce, and a slower one)
    for k, gap_s in enumerate((40e-6, 120e-6, 700e-6, 2e-3, 60e-6, 300e-6)):
        t += gap_s
        fw.board.step(t)
        if k % 2 == 0:
            fw.board.open_estop_loop()
        else:
            fw.board.close_estop_loop()
    cut_s = fw.board.estop_cut_latency_s
    assert cut_s is not None and cut_s < CUT_BOUND_S
    assert not fw.board.model.estop_open
    fw.run(0.5, COMMAND)
    assert not moving(fw)
    assert fw.driver.estop_engaged
    assert fw.board.fault_flags & p.Fault.ESTOP
    assert not fw.board.fault_flags & p.Fault.ESTOP_OPEN
    # a single bounce far shorter than the 1 ms schedule still trips it (the ISR latches)
    assert fw.driver.set_estop(False) is None
    fw.run(0.2, COMMAND)
    assert moving(fw)
    fw.board.step(fw.t_s + 0.0002)
    fw.board.open_estop_loop()
    fw.board.step(fw.t_s + 0.00022)
    fw.board.close_estop_loop()
    fw.run(0.3, COMMAND)
    assert not moving(fw) and fw.driver.estop_engaged


def test_a_reconnect_does_not_release_the_host_latch(fw) -> None:
    fw.connect()
    fw.run(0.2, COMMAND)
    fw.board.open_estop_loop()
    fw.run(0.05, COMMAND)
    fw.board.close_estop_loop()
    fw.board.vanish()  # the cable out and in: the reconnect's HELLO clears the board's latch
    fw.run(0.6, COMMAND)
    fw.board.come_back()
    fw.run(1.0, COMMAND)
    assert fw.backend.status().state.value == "connected"
    assert not fw.board.fault_flags & p.Fault.ESTOP
    assert fw.driver.estop_engaged  # the host still holds it until the operator releases
    assert fw.board.targets_rad_s == (0.0, 0.0, 0.0)
    assert fw.driver.set_estop(False) is None
    assert not fw.driver.estop_engaged
    fw.run(0.1, COMMAND)
    assert fw.board.targets_rad_s == COMMAND


def test_driver_fault_output_stops_the_motors_while_it_lasts(fw) -> None:
    fw.connect()
    fw.run(0.3, COMMAND)
    fw.board.set_driver_fault(True)
    fw.run(0.05, COMMAND)
    assert fw.board.fault_flags & p.Fault.DRIVER
    assert not moving(fw)
    diag = fw.driver.diagnostics(fw.t_s)
    assert diag.level == WARN and "DRIVER" in diag.message
    fw.run(0.3, COMMAND)
    assert not moving(fw)
    fw.board.set_driver_fault(False)
    fw.run(0.3, COMMAND)  # recovered for 0.1 s: the host's next commands drive again
    assert not fw.board.fault_flags & p.Fault.DRIVER
    assert fw.board.targets_rad_s == COMMAND
    assert moving(fw)
    assert not fw.driver.estop_engaged  # a driver fault is no e-stop


def _status_faults_until(port, frames, wanted, deadline_s: float) -> int:
    """Read STATUS frames until one has all bits of ``wanted``; its fault flags (0: none)."""
    seq = 100
    while time.monotonic() < deadline_s:
        seq = (seq + 1) % 256
        port.write(p.encode_message(p.Heartbeat(0), seq))
        time.sleep(0.05)
        for frame in frames.feed(port.read(4096)):
            message = p.decode_message(frame)
            if isinstance(message, p.Status) and message.fault_flags & wanted == wanted:
                return message.fault_flags
    return 0


@pytest.mark.parametrize("plant", ["first-order", "dynamic"])
def test_the_command_line_board_opens_the_loop_from_its_stdin(tmp_path: Path, plant: str) -> None:
    """Real time, from a shell: the harness (first-order) or the twin (dynamic) takes
    ``estop open`` typed on its stdin while a host is connected."""
    serial = pytest.importorskip("serial")
    try:
        locate_harness(), locate_firmware()
    except SimavrUnavailableError as exc:
        pytest.skip(f"firmware board unavailable: {exc}")
    link = tmp_path / "board"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "omni_base.drivers.simavr_board",
            "--plant",
            plant,
            "--link",
            str(link),
            "--eeprom",
            "-",
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO_ROOT,
    )
    try:
        proc.stdout.readline()  # the pty: the board is up
        port = serial.Serial(str(link), 115200, timeout=0)
        frames = p.FrameParser()
        deadline = time.monotonic() + 30.0  # generous: two busy cores
        port.write(p.encode_message(p.Hello(watchdog_ms=1000, report_period_ms=20), 0))
        assert _status_faults_until(port, frames, 0, deadline) & p.Fault.ESTOP == 0
        proc.stdin.write("estop open\n")
        proc.stdin.flush()
        flags = _status_faults_until(port, frames, p.Fault.ESTOP | p.Fault.ESTOP_OPEN, deadline)
        assert flags & p.Fault.ESTOP_OPEN, "no STATUS with ESTOP_OPEN"
        proc.stdin.write("estop closed\n")
        proc.stdin.flush()
        # closed: ESTOP stays (latched), ESTOP_OPEN goes
        while time.monotonic() < deadline:
            flags = _status_faults_until(port, frames, p.Fault.ESTOP, deadline)
            if not flags & p.Fault.ESTOP_OPEN:
                break
        assert flags & p.Fault.ESTOP and not flags & p.Fault.ESTOP_OPEN
        port.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err


def test_opening_the_loop_during_exp_6_3_on_the_twin_leaves_no_target(tmp_path: Path) -> None:
    """The coupled twin (the firmware driving the dynamic base) tracking exp-6.3 under the
    package's supervised pose loop at the nodes' 50 Hz, the driver's latched ``estop_state``
    fed to the controller's supervisor as the node does: the loop opened mid-circle cuts the
    drive within a millisecond of board time, the trajectory is aborted, and neither closing
    the loop nor the host's clearing it moves the base again."""
    try:
        locate_harness(), locate_firmware()
    except SimavrUnavailableError as exc:
        pytest.skip(f"firmware board unavailable: {exc}")
    from omni_base.control import ControllerConfig, PoseController
    from omni_base.kinematics import BaseGeometry
    from omni_base.sim.dynamics import DynamicPlantConfig, tuned_velocity_gains
    from omni_base.sim.scenarios import SCENARIOS
    from omni_base.supervision import ABORTED, ACCEPTED, ControllerSupervisor, Mode
    from omni_base.tools.twin_runs import DT_S, Twin

    plant = DynamicPlantConfig()
    # The gains the driver sends by default (config/omni_base.yaml: D10 on this base).
    twin = Twin(plant, tuned_velocity_gains(BaseGeometry(), plant))
    statuses = []
    try:
        twin.wait_ready()
        supervisor = ControllerSupervisor(PoseController(twin.geometry, ControllerConfig()))
        start_s = twin.t_s

        def apply(decision) -> None:
            statuses.extend(decision.statuses)
            if decision.wheel_speeds_rad_s is not None:
                twin.driver.set_wheel_command(decision.wheel_speeds_rad_s, twin.t_s)

        def run(duration_s: float) -> None:
            """The node's 50 Hz: estop_state when it changes, then the odometry's step."""
            end_s = twin.t_s + duration_s
            k = 0
            while twin.t_s < end_s - 1e-9:
                if k % 4 == 0:  # every 20 ms
                    now_s = twin.t_s - start_s
                    if twin.driver.estop_engaged != supervisor.estop_engaged:
                        apply(supervisor.on_estop(twin.driver.estop_engaged, now_s))
                    pose = twin.driver.estimate.pose
                    apply(supervisor.on_odometry(round(now_s * 1e9), pose, now_s))
                twin.sleep(DT_S)
                twin.driver.update(twin.t_s)
                k += 1

        apply(supervisor.on_trajectory(SCENARIOS["exp-6.3"].trajectory, 0.0))
        assert [s.state for s in statuses] == [ACCEPTED]
        run(4.0)
        assert max(abs(w) for w in twin.board.wheel_speeds_rad_s) > 0.5  # on the circle
        twin.board.open_estop_loop()
        twin.sleep(0.002)  # 2 ms of board time
        cut_s = twin.board.estop_cut_latency_s
        assert cut_s is not None and 0.0 <= cut_s < CUT_BOUND_S, cut_s
        run(1.0)  # the base coasts to rest; the supervisor has heard estop_state
        assert supervisor.mode is Mode.IDLE and supervisor.active_tag is None
        assert statuses[-1].state == ABORTED and statuses[-1].cause == "estop", statuses
        assert max(abs(w) for w in twin.board.wheel_speeds_rad_s) < 0.05  # at rest
        rest = twin.board.pose
        twin.board.close_estop_loop()
        run(1.0)  # closed: the board stays latched, the base where it stopped
        assert twin.driver.estop_engaged
        assert twin.board.targets_rad_s == (0.0, 0.0, 0.0)
        assert twin.driver.set_estop(False) is None  # the host clears it
        run(1.5)
        assert not twin.driver.estop_engaged and not supervisor.estop_engaged
        assert supervisor.mode is Mode.IDLE and supervisor.active_tag is None
        assert twin.board.targets_rad_s == (0.0, 0.0, 0.0)
        moved_m = math.hypot(twin.board.pose[0] - rest[0], twin.board.pose[1] - rest[1])
        assert moved_m < 1e-4, f"moved {moved_m * 1000:.3f} mm after the release"
        assert abs(twin.board.pose[2] - rest[2]) < 1e-3
        assert [s.state for s in statuses].count(ABORTED) == 1
    finally:
        twin.close()
