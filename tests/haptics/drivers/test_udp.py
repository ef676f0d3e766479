"""The udp packet format, the receive filter (each kind of bad packet sent as raw bytes), and the
loopback controller process."""
import re
import signal
import socket
import struct
import time

import numpy as np
import pytest

from haptics.drivers.base import Command, DriverLost, RobotState
from haptics.drivers.loopback import missed_cycles
from haptics.drivers.protocol import (
    HEADER, STATUS_COMMAND_STALE, TAG_SIZE, TYPE_COMMAND, TYPE_STATE, LinkKey, ProtocolError, command_fields,
    command_from, decode, encode, new_key_file, state_fields, state_from,
)
from haptics.drivers.udp import UdpDriver
from haptics.loop import HapticLoop
from haptics.safety import SafetyLimits, SafetyMonitor


KEY = LinkKey(bytes(range(32)))
HOST, CONTROLLER = 0x1234567, 0x7654321  # the session ids of the driver under test and of its controller


def a_state(seq=1):
    rng = np.random.default_rng(seq)
    return RobotState(0.0, rng.normal(size=7), rng.normal(size=7), rng.normal(size=6), np.array([0.4, 0.0, 0.5]),
                      np.array([1.0, 0, 0, 0]), np.zeros(6), seq, 0)


def state_packet(seq, timestamp, state=None):
    return encode(TYPE_STATE, seq, timestamp, state_fields(state or a_state(seq)), KEY, CONTROLLER, HOST)


def test_state_and_command_round_trip_exactly():
    s = a_state(7)
    p = decode(encode(TYPE_STATE, 7, 12.5, state_fields(s, rejected=3), KEY), KEY)
    back = state_from(p)
    assert p.sequence == 7 and p.timestamp == 12.5 and p.fields[-2] == 3
    for name in ("q", "dq", "wrench_sensor", "flange_pos", "flange_quat", "flange_twist"):
        assert np.array_equal(getattr(back, name), getattr(s, name))
    for cmd in (Command.hold(), Command.cartesian_velocity([0.1, -0.2, 0.3, 0, 0.01, 0]),
                Command.joint_position(np.arange(7) * 0.1), Command.cartesian_position([0.4, 0, 0.5], [0, 1, 0, 0])):
        got = command_from(decode(encode(TYPE_COMMAND, 1, 0.0, command_fields(cmd), KEY), KEY))
        assert got.mode == cmd.mode and np.array_equal(got.values, cmd.values)


def test_header_layout_is_as_documented():
    import hashlib
    import hmac

    raw = encode(TYPE_COMMAND, 0x01020304, 1.0, command_fields(Command.hold()), KEY, HOST, CONTROLLER)
    assert raw[:4] == b"RSHP" and raw[4] == 2 and raw[5] == TYPE_COMMAND
    assert struct.unpack_from("<H", raw, 6)[0] == len(raw) - HEADER.size - TAG_SIZE == 60
    assert struct.unpack_from("<I", raw, 8)[0] == 0x01020304 and struct.unpack_from("<d", raw, 20)[0] == 1.0
    assert struct.unpack_from("<II", raw, 12) == (HOST, CONTROLLER)
    assert raw[-32:] == hmac.new(bytes(range(32)), raw[:-32], hashlib.sha256).digest()  # the standard library's HMAC
    assert HEADER.size == 28 and len(state_packet(1, 0.0)) == 28 + 276 + 32


def test_every_single_bit_flip_is_rejected():
    raw = bytearray(state_packet(5, 1.0))
    for bit in range(len(raw) * 8):
        bad = bytearray(raw)
        bad[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(ProtocolError):
            decode(bytes(bad), KEY)


class FakeController:
    """A plain socket sending crafted bytes to the driver."""

    def __init__(self, driver):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.driver = driver

    def send(self, raw):
        self.sock.sendto(raw, self.driver.address)

    def deliver(self, *raws):
        for raw in raws:
            self.send(raw)
        time.sleep(0.01)
        return self.driver.poll()


@pytest.fixture
def driver_and_controller():
    now = [100.0]
    driver = UdpDriver(("127.0.0.1", 9), KEY, max_age_s=0.05, clock=lambda: now[0])
    driver.session = driver.filter.session = HOST  # known, so that the fake controller can echo it
    fake = FakeController(driver)
    yield driver, fake, now
    driver.close()
    fake.sock.close()


def test_each_kind_of_bad_packet_is_rejected_and_counted(driver_and_controller):
    driver, fake, now = driver_and_controller
    good = state_packet(10, 100.0)
    assert fake.deliver(good) == 1 and driver.read().stamp == 10
    header_only = good[:HEADER.size]
    bad_magic = b"XXXX" + good[4:]
    bad_crc = good[:-1] + bytes([good[-1] ^ 0xFF])
    v2 = bytearray(state_packet(11, 100.0))
    v2[4] = 1  # an authentic packet of another version
    v2 = bytes(v2[:-TAG_SIZE]) + KEY.sign(bytes(v2[:-TAG_SIZE]))
    wrong_length = state_packet(12, 100.0)[:-TAG_SIZE - 40]
    wrong_length = wrong_length + KEY.sign(wrong_length)
    command_not_state = encode(TYPE_COMMAND, 13, 100.0, command_fields(Command.hold()), KEY, CONTROLLER, HOST)
    assert fake.deliver(b"", b"\x00" * 7, header_only, bad_magic, wrong_length, command_not_state) == 0
    assert fake.deliver(bad_crc) == 0 and fake.deliver(v2) == 0
    assert fake.deliver(good) == 0  # duplicate
    assert fake.deliver(state_packet(20, 100.01)) == 1
    assert fake.deliver(state_packet(15, 100.005)) == 0  # out of order
    now[0] = 100.2
    assert fake.deliver(state_packet(21, 100.02)) == 0  # 180 ms old: stale
    assert fake.deliver(state_packet(22, 100.19)) == 1
    assert driver.counts == {"malformed": 6, "forged": 1, "bad_version": 1, "replayed": 0, "duplicate": 1,
                             "out_of_order": 1, "stale": 1}
    assert driver.read().stamp == 22


def test_sequence_numbers_may_wrap(driver_and_controller):
    driver, fake, now = driver_and_controller
    assert fake.deliver(state_packet(0xFFFFFFFE, 100.0)) == 1
    assert fake.deliver(state_packet(0xFFFFFFFF, 100.0), state_packet(0, 100.0), state_packet(1, 100.0)) == 3
    assert fake.deliver(state_packet(0xFFFFFFFF, 100.0)) == 0 and driver.counts["duplicate"] == 1


class Still:  # an admittance that always asks for the same motion
    def step(self, wrench):
        return np.array([0.05, 0, 0, 0, 0, 0])


class Identity:  # a wrench processor that reads no load
    def step(self, raw, rotation):
        return np.zeros(6)


def test_ten_thousand_malformed_packets_no_crash_all_counted_then_safety_stops_on_stale_data(driver_and_controller):
    driver, fake, now = driver_and_controller
    rng = np.random.default_rng(0)
    good = state_packet(1, 100.0)
    assert fake.deliver(good) == 1
    kinds = 0
    for batch in range(200):
        junk = []
        for i in range(50):
            n = int(rng.integers(0, 400))
            raw = bytes(rng.integers(0, 256, n, dtype=np.uint8))
            if i % 2:  # garbled valid packets, not just noise
                raw = bytearray(state_packet(2 + batch, 100.0))
                raw[int(rng.integers(0, len(raw)))] ^= int(rng.integers(1, 256))
                raw = bytes(raw)
            junk.append(raw)
        assert fake.deliver(*junk) == 0
        kinds += len(junk)
    assert kinds == 10_000 and driver.filter.rejected == 10_000 and driver.filter.accepted == 1
    # The link now carries nothing valid: the haptic loop's watchdog stops and holds the robot.
    sent = []
    driver.send = sent.append

    safety = SafetyMonitor(SafetyLimits(ramp_time_s=0.0))
    loop = HapticLoop(driver, Still(), safety, wrench_processor=Identity())
    safety.enable(0.0)
    for _ in range(6):
        fake.deliver(b"\x01\x02")
        loop.scheduler.step()
    assert [c.mode for c in sent] == ["cartesian_velocity", "cartesian_velocity", "cartesian_velocity", "hold", "hold", "hold"]
    assert safety.tripped == "stale_sensor"


def test_a_command_with_nan_never_goes_on_the_wire(driver_and_controller):
    driver, fake, now = driver_and_controller
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(2.0)
    driver.controller = listener.getsockname()
    try:
        driver.send(Command.cartesian_velocity([np.nan, 0, 0, 0, 0, 0]))
        sent = command_from(decode(listener.recv(2048), KEY))
    finally:
        listener.close()
    assert sent.mode == "hold" and driver.rejected_commands == 1


# --- the loopback controller process -------------------------------------------------------------

@pytest.fixture
def key_file(tmp_path):
    return new_key_file(tmp_path / "robot.key")


def _logged_after(missed_log, since: float, timeout_s: float = 10.0) -> list[float]:
    """How late (s) each state the loopback logged from `since` on went out, once it has logged one
    (the latest comes first; a thawed process on a busy machine may take a while to run its tick)."""
    deadline = time.monotonic() + timeout_s
    while not (late := [late for _, late in missed_cycles(missed_log, since)]) and time.monotonic() < deadline:
        time.sleep(0.01)
    return late


@pytest.fixture
def loopback_process(key_file, start_loopback):
    proc, (_, port) = start_loopback(key_file, "--command-timeout", "0.05")
    yield proc, port
    proc.terminate()  # SIGTERM: the controller finishes its tick, closes its socket and exits 0
    _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0 and "Traceback" not in err, err


@pytest.fixture
def loopback(loopback_process):
    return loopback_process[1]


def test_a_silence_of_the_host_longer_than_the_loss_limit_is_not_a_lost_link(loopback_process, key_file):
    """A session being built, or paused, reads nothing for a while: the controller's states queue,
    go stale and fill the socket's buffer, after which the kernel drops the fresh ones. The first
    read after it asks again; a controller that stopped answering meanwhile is still a lost link,
    and the controller, thawed, has logged the cycles it missed."""
    proc, port = loopback_process
    driver = UdpDriver(("127.0.0.1", port), key_file)
    try:
        driver.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # full within ms: the overflow, quickly
        before = driver.wait_for_state(timeout_s=20.0)
        time.sleep(2 * driver.lost_after_s)
        driver.advance_to(0.0)
        assert driver.read().stamp > before.stamp and driver.backlog_dropped > 0
        assert driver.clock() - driver._last_accepted < driver.lost_after_s
        frozen = time.monotonic()
        proc.send_signal(signal.SIGSTOP)  # frozen: no state comes, whatever the host asks
        try:
            time.sleep(2 * driver.lost_after_s)
            asked = time.monotonic()
            with pytest.raises(DriverLost, match=r"within 0.25 s of resuming after \d+\.\d{3} s without listening"):
                driver.advance_to(0.0)
            assert time.monotonic() - asked >= driver.lost_after_s
            # the loop's resume before paced ticks: the same refusal is a safe stop
            safety = SafetyMonitor(SafetyLimits())
            loop = HapticLoop(driver, Still(), safety, wrench_processor=Identity())
            loop.resume()
            assert loop.stop_reason.startswith("driver lost: DriverLost") and safety.tripped == "driver_lost"
            assert loop.sent.mode == "hold"
        finally:
            proc.send_signal(signal.SIGCONT)
            thawed = time.monotonic()
        # the loopback logs the cycles it missed (`--missed-log`): its states went out about as late as it
        # was frozen (a busy machine may deliver the stop, or run the thawed process, a while late)
        late = _logged_after(proc.missed_log, frozen)
        assert late and 0.5 * (thawed - frozen) < max(late) < thawed - frozen + 0.5, (late, thawed - frozen)
    finally:
        driver.close()


def test_loopback_arm_follows_commands_and_holds_when_they_stop(loopback, key_file):
    driver = UdpDriver(("127.0.0.1", loopback), key_file)
    try:
        start = driver.wait_for_state(timeout_s=20.0)
        t0 = time.monotonic()
        followed = []  # x speeds the controller reported while our commands were fresh
        while time.monotonic() - t0 < 0.5:
            driver.send(Command.cartesian_velocity([0.05, 0, 0, 0, 0, 0]))
            time.sleep(0.002)
            driver.poll()
            s = driver.read()
            if not s.status & STATUS_COMMAND_STALE:
                followed.append(s.flange_twist[0])
        moving = driver.read()
        # A loaded machine can make the controller read a command too late (it then rejects it as
        # stale and holds: fail safe), so the mean speed is only bounded above; while commands were
        # fresh the arm sped up along +x towards the commanded 0.05 m/s, never beyond it.
        moved = moving.flange_pos - start.flange_pos
        assert 0.0 < moved[0] / (moving.time - start.time) < 0.055
        assert np.all(np.abs(moved[1:]) < 0.1 * moved[0])
        assert followed and 0.025 < max(followed) < 0.055
        # Commands stop: the controller's own watchdog holds the arm.
        end = time.monotonic() + 5.0
        while time.monotonic() < end:
            time.sleep(0.01)
            driver.poll()
            s = driver.read()
            if s.status & STATUS_COMMAND_STALE and np.linalg.norm(s.flange_twist[:3]) < 1e-3:
                break
        assert s.status & STATUS_COMMAND_STALE and np.linalg.norm(s.flange_twist[:3]) < 1e-3
        # Bad commands sent to the controller are rejected and counted in its state packets.
        rejected_before = driver.controller_rejected  # stale commands under load count here too
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        nan_cmd = encode(TYPE_COMMAND, 10**6, time.monotonic(), (3, np.nan, 0, 0, 0, 0, 0, 0), LinkKey.from_file(key_file))
        for junk in (b"junk", nan_cmd, b"RSHP" + bytes(40)):
            raw.sendto(junk, ("127.0.0.1", loopback))
        raw.close()
        end = time.monotonic() + 5.0
        while time.monotonic() < end and driver.controller_rejected < rejected_before + 3:
            driver.send(Command.hold())
            time.sleep(0.005)
            driver.poll()
        assert driver.controller_rejected >= rejected_before + 3
        end = time.monotonic() + 5.0  # a hold read too late is rejected as stale: send another
        while time.monotonic() < end and driver.controller_ack != driver._sequence:
            driver.send(Command.hold())
            time.sleep(0.02)
            driver.poll()
        assert driver.controller_ack == driver._sequence  # the last hold command was accepted and acknowledged
    finally:
        driver.close()


# --- PROTOCOL.md is the specification: its layout must decode what the code puts on the wire -------

def _protocol_doc():
    from pathlib import Path

    import haptics.drivers

    return (Path(haptics.drivers.__file__).parent / "PROTOCOL.md").read_text()


def _a_real_state_datagram():
    """A state packet as the loopback controller sends it (in-process, one tick), raw bytes."""
    from haptics.drivers.loopback import LoopbackController

    controller = LoopbackController(KEY, port=0)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))
    client.settimeout(2.0)
    try:
        bound = encode(TYPE_COMMAND, 41, 5.0, command_fields(Command.hold()), KEY, HOST, controller.session)
        client.sendto(bound, ("127.0.0.1", controller.port))
        time.sleep(0.01)
        controller.tick(now=5.001, sim_time=0.001)
        raw = client.recv(2048)
    finally:
        client.close()
        controller.sock.close()
    return raw, controller


def test_protocol_document_layout_decodes_a_real_packet():
    from haptics.drivers.protocol import COMMAND, MODE_CODES, STATE, VERSION

    doc = _protocol_doc()
    assert f"version {VERSION}" in doc.splitlines()[0]
    header_format, header_size = re.search(r"Header format `([^`]+)` \((\d+) bytes\)", doc).groups()
    assert (header_format, int(header_size)) == (HEADER.format, HEADER.size)
    state_size, state_format = re.search(r"STATE payload \(type 1, (\d+) bytes, `([^`]+)`\)", doc).groups()
    command_size, command_format = re.search(r"COMMAND payload \(type 2, (\d+) bytes, `([^`]+)`\)", doc).groups()
    assert (state_format, int(state_size)) == (STATE.format, STATE.size)
    assert (command_format, int(command_size)) == (COMMAND.format, COMMAND.size)
    modes = dict((name, int(code)) for code, name in re.findall(r"^\| (\d) \| (\w+) \|", doc, re.M))
    assert modes == MODE_CODES

    raw, controller = _a_real_state_datagram()
    # The packet table's rows: offset, size, field and struct type, read with struct alone.
    rows = re.findall(r"^\|\s*(\d+)\s*\|\s*(\d+)\s*\|\s*([\w ]+?)\s*\|\s*`(\w+)`\s*\|", doc, re.M)
    fields = {name: struct.unpack_from("<" + fmt, raw, int(offset))[0] for offset, size, name, fmt in rows
              if struct.calcsize("<" + fmt) == int(size)}
    assert set(fields) == {"magic", "version", "type", "payload length", "sequence", "session", "peer", "timestamp"}
    assert fields["magic"] == b"RSHP" and fields["version"] == VERSION and fields["type"] == TYPE_STATE
    assert fields["payload length"] == int(state_size) and len(raw) == int(header_size) + int(state_size) + TAG_SIZE
    assert fields["sequence"] == 1 and fields["timestamp"] == 5.001
    assert (fields["session"], fields["peer"]) == (controller.session, HOST)  # the controller echoes our session
    assert "tag  " in doc and KEY.verify(raw[:-TAG_SIZE], raw[-TAG_SIZE:])
    payload = struct.unpack_from(state_format, raw, int(header_size))
    sample = controller.sim.read()
    # The documented double ranges: q 0-6, dq 7-13, F/T 14-19, position 20-22, quaternion 23-26, twist 27-32.
    for name, (lo, hi) in {"q": (0, 6), "dq": (7, 13), "wrench_sensor": (14, 19), "flange_pos": (20, 22),
                           "flange_quat": (23, 26), "flange_twist": (27, 32)}.items():
        assert f"| {lo}–{hi} " in doc
        np.testing.assert_array_equal(payload[lo:hi + 1], getattr(sample, name))
    status, rejected, ack = payload[33:]
    assert (status, rejected, ack) == (0, 0, 41)  # a fresh command, none rejected, command 41 acknowledged


def test_the_loopback_arm_s_wrist_sensor_weighs_the_tool_mounted_on_its_flange():
    """`--tool-mass 1.2 --tool-com 0,0.02,0.05`: held at rest, the sensor reads the tool's weight
    m g in the sensor frame (the ATI convention: along gravity) and its moment com x (m g)."""
    from haptics.drivers.loopback import HOME, arm_alone
    from haptics.drivers.sim import SimDriver
    from haptics.robot.rotations import quat_to_matrix

    com = np.array([0.0, 0.02, 0.05])
    sim = SimDriver(arm_alone(1.2, com))
    sim.set_joint_positions(HOME)
    state = sim.read()
    weight = quat_to_matrix(state.flange_quat).T @ np.array([0.0, 0.0, -1.2 * 9.81])  # base axes = world's
    np.testing.assert_allclose(state.wrench_sensor[:3], weight, atol=1e-6)
    np.testing.assert_allclose(state.wrench_sensor[3:], np.cross(com, weight), atol=1e-6)
    bare = SimDriver(arm_alone())
    bare.set_joint_positions(HOME)
    np.testing.assert_allclose(bare.read().wrench_sensor, np.zeros(6), atol=1e-9)


@pytest.mark.parametrize("option, message", [
    (("--tool-mass", "-1"), r"--tool-mass: must be a mass between 0 and 5 kg \(the arm's payload\), got -1\.0"),
    (("--tool-mass", "nan"), r"--tool-mass: must be a mass between 0 and 5 kg"),
    (("--tool-com", "0,0"), r"--tool-com: must be three finite numbers X,Y,Z \(m\), got '0,0'"),
])
def test_the_loopback_refuses_a_bad_tool_naming_the_option(key_file, capsys, option, message):
    from haptics.drivers.loopback import main

    assert main(["--key", str(key_file), *option]) == 2
    assert re.search(r"^loopback: " + message, capsys.readouterr().err)


def test_the_loopback_refuses_a_missed_log_it_cannot_write_naming_it(key_file, tmp_path, capsys):
    from haptics.drivers.loopback import main

    where = tmp_path / "no such folder" / "missed.log"
    assert main(["--key", str(key_file), "--missed-log", str(where)]) == 2
    assert re.search(r"^loopback: --missed-log: cannot write .*no such folder/missed\.log: No such file",
                     capsys.readouterr().err)


def test_the_loopback_takes_a_negative_vector_as_the_option_s_value(key_file, capsys):
    """`--tool-com -0.01,0,0.05` (argparse alone reads "-0.01,0,0.05" as an unknown option): parsed,
    it is the tool's too large mass that stops the start, before any socket is bound."""
    from haptics.drivers.loopback import main

    assert main(["--key", str(key_file), "--tool-com", "-0.01,0,0.05", "--hand-reach", "-1e-3,0,0",
                 "--tool-mass", "9"]) == 2
    assert re.search(r"^loopback: --tool-mass: must be a mass between 0 and 5 kg", capsys.readouterr().err)
