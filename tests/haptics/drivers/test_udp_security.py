"""Authenticated robot packets (protocol version 2): key files only the user can read, and 10,000
forged or replayed packets rejected and counted on both ends, none of them obeyed or believed."""
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

from haptics.drivers.base import Command, RobotState
from haptics.drivers.protocol import (TAG_SIZE, TYPE_COMMAND, TYPE_STATE, KeyFileError, LinkKey, command_fields, encode,
                                      new_key_file, state_fields)
from haptics.drivers.udp import UdpDriver

KEY = LinkKey(bytes(range(100, 132)))
OTHER_KEY = LinkKey(bytes(range(32)))


def a_state(x):
    return RobotState(0.0, np.zeros(7), np.zeros(7), np.zeros(6), np.array([x, 0.0, 0.5]), np.array([1.0, 0, 0, 0]),
                      np.zeros(6))


# --- key files ------------------------------------------------------------------------------------

def test_a_new_key_file_is_private_and_reads_back(tmp_path):
    path = new_key_file(tmp_path / "robot.key")
    assert os.stat(path).st_mode & 0o777 == 0o600
    key = LinkKey.from_file(path)
    assert key.sign(b"x") == LinkKey(bytes.fromhex(path.read_text())).sign(b"x")
    assert "secret" in repr(key) and path.read_text().strip() not in repr(key)
    with pytest.raises(FileExistsError):
        new_key_file(path)  # never overwrites a key


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660, 0o602])
def test_a_key_file_others_may_access_is_refused_with_the_fix(tmp_path, mode):
    path = new_key_file(tmp_path / "robot.key")
    os.chmod(path, mode)
    with pytest.raises(KeyFileError, match=rf"group or others may access it \(mode {mode:04o}\); only you may: chmod 600"):
        LinkKey.from_file(path)
    with pytest.raises(KeyFileError):
        UdpDriver(("127.0.0.1", 9), path)  # no driver, so nothing is ever sent with it


@pytest.mark.parametrize("text,message", [("abcd" * 8, "at least 32 bytes"), ("zz" * 40, "hexadecimal digits"),
                                          (None, "cannot be read")])
def test_a_key_file_that_holds_no_key_is_refused(tmp_path, text, message):
    path = tmp_path / "robot.key"
    if text is not None:
        path.write_text(text)
        os.chmod(path, 0o600)
    with pytest.raises(KeyFileError, match=message):
        LinkKey.from_file(path)


def test_the_loopback_controller_refuses_a_readable_key_in_one_line(tmp_path):
    path = new_key_file(tmp_path / "robot.key")
    os.chmod(path, 0o644)
    proc = subprocess.run([sys.executable, "-m", "haptics.drivers.loopback", "--key", str(path), "--port", "0"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [f"loopback: key file {path}: group or others may access it (mode 0644); "
                                                f"only you may: chmod 600 {path}"]


# --- the host: forged and replayed states ---------------------------------------------------------

def deliver(driver, sender, packets, batch=50):
    """Send packets to the driver in batches it can buffer; return how many it accepted."""
    accepted = 0
    for i in range(0, len(packets), batch):
        for raw in packets[i:i + batch]:
            sender.sendto(raw, driver.address)
        accepted += driver.poll()
    return accepted


def test_ten_thousand_forged_or_replayed_states_are_rejected_counted_and_never_believed():
    rng = np.random.default_rng(1)
    now = [50.0]
    driver = UdpDriver(("127.0.0.1", 9), KEY, clock=lambda: now[0])
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    controller_a, controller_b = 0xA, 0xB
    try:
        # A previous host session, recorded by an attacker: authentic, but bound to another host.
        earlier = [encode(TYPE_STATE, s, 50.0, state_fields(a_state(9.0)), KEY, controller_a, driver.session ^ 0xFF)
                   for s in range(1, 2001)]
        # The controller's stream A, then it restarts as stream B (which replaces A).
        stream_a = [encode(TYPE_STATE, s, 50.0, state_fields(a_state(0.1)), KEY, controller_a, driver.session)
                    for s in range(1, 1001)]
        assert deliver(driver, sender, stream_a) == 1000
        stream_b = [encode(TYPE_STATE, s, 50.0, state_fields(a_state(0.4)), KEY, controller_b, driver.session)
                    for s in range(1, 11)]
        assert deliver(driver, sender, stream_b) == 10 and driver.filter.stream == controller_b
        believed = driver.read()
        accepted = driver.filter.accepted

        good = stream_b[-1]
        forged = []
        for i in range(2000):  # the attacker's own states, with made-up tags
            raw = encode(TYPE_STATE, 100 + i, 50.0, state_fields(a_state(5.0)), KEY, controller_b, driver.session)
            forged.append(raw[:-TAG_SIZE] + bytes(rng.integers(0, 256, TAG_SIZE, dtype=np.uint8)))
        forged += [encode(TYPE_STATE, 100 + i, 50.0, state_fields(a_state(5.0)), OTHER_KEY, controller_b, driver.session)
                   for i in range(2000)]  # signed with a key that is not the link's
        magic_hits = 0
        for i in range(1000):  # a good packet, one bit changed (a higher sequence number, a new position...)
            bad = bytearray(good)
            bit = int(rng.integers(0, (len(bad) - TAG_SIZE) * 8))
            magic_hits += bit < 32
            bad[bit // 8] ^= 1 << (bit % 8)
            forged.append(bytes(bad))
        replayed = earlier + stream_a * 2 + stream_b * 100  # 2000 other-session, 2000 replaced-stream, 1000 in-stream
        packets = forged + replayed
        assert len(forged) == 5000 and len(replayed) == 4000 + 1000
        order = rng.permutation(len(packets))
        assert deliver(driver, sender, [packets[i] for i in order]) == 0
        counts = driver.counts
        assert counts["malformed"] == magic_hits and counts["forged"] == 5000 - magic_hits  # a changed magic: not ours
        assert counts["replayed"] == 4000  # another host's session, and the replaced stream A
        assert counts["duplicate"] + counts["out_of_order"] == 1000
        assert driver.filter.rejected == 10_000 and driver.filter.accepted == accepted
        assert np.array_equal(driver.read().flange_pos, believed.flange_pos) and driver.read().stamp == 10
    finally:
        driver.close()
        sender.close()


# --- the controller: forged and replayed commands -------------------------------------------------

def test_forged_or_replayed_commands_never_move_the_loopback_arm():
    from haptics.drivers.loopback import LoopbackController

    controller = LoopbackController(KEY, port=0)
    host = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    host.bind(("127.0.0.1", 0))
    target = ("127.0.0.1", controller.port)
    push = command_fields(Command.cartesian_velocity([0.2, 0, 0, 0, 0, 0]))
    try:
        start = controller.sim.read().flange_pos.copy()
        attacks = []
        attacks += [encode(TYPE_COMMAND, i, 1.0, push, OTHER_KEY, 0x99, controller.session) for i in range(1, 1001)]
        # Recorded from an earlier run of the controller: bound to its old session.
        attacks += [encode(TYPE_COMMAND, i, 1.0, push, KEY, 0x99, controller.session ^ 0xFF) for i in range(1, 1001)]
        for i in range(0, len(attacks), 50):
            for raw in attacks[i:i + 50]:
                host.sendto(raw, target)
            controller.take_commands(now=1.0)
        # A hello (peer 0) is answered but never obeyed: a recorded hello replayed does not move the arm.
        host.sendto(encode(TYPE_COMMAND, 1, 1.0, push, KEY, 0x99, 0), target)
        for k in range(1, 101):
            controller.tick(now=1.0 + k * 0.001, sim_time=k * 0.001)
        assert controller.filter.counts["forged"] == 1000 and controller.filter.counts["replayed"] == 1000
        assert controller.filter.accepted == 0 and controller.filter.hellos == 1 and controller.ack == 0
        assert np.linalg.norm(controller.sim.read().flange_pos - start) < 1e-4
        host.settimeout(1.0)
        reply = host.recv(2048)  # the hello got states, echoing its session
        assert int.from_bytes(reply[16:20], "little") == 0x99
    finally:
        host.close()
        controller.sock.close()
