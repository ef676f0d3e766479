"""The Appendix D marker stream: format, UDP server and client, replay, malformed packets."""

import struct

import numpy as np
import pytest

from studio.ar import markers
from studio.biomech.io import read_csv_table


def test_the_datagram_is_num_markers_times_x_y_z_visible_float64_in_mm():
    packet = markers.encode([[0.1, 0.2, 0.3], [1.0, -2.0, 0.5], [0, 0, 0]], [True, False, True])
    assert len(packet) == 3 * 4 * 8
    values = struct.unpack("<12d", packet)  # what the thesis's C++ server sends
    assert values[:4] == (100.0, 200.0, 300.0, 1.0) and values[4:8] == (1000.0, -2000.0, 500.0, 0.0)
    pos, vis = markers.decode(packet, 3)
    assert np.allclose(pos, [[0.1, 0.2, 0.3], [1.0, -2.0, 0.5], [0, 0, 0]]) and vis.tolist() == [True, False, True]


@pytest.mark.parametrize("packet, match", [
    (b"\x00" * 95, "95 bytes, a 3-marker sample is 96"),
    (struct.pack("<12d", *([np.nan] + [0.0] * 11)), "non-finite"),
    (struct.pack("<12d", *([0.0] * 3 + [0.5] + [0.0] * 8)), "visible flags must be 0 or 1"),
])
def test_malformed_packets_are_refused_with_the_reason(packet, match):
    with pytest.raises(markers.MalformedPacket, match=match):
        markers.decode(packet, 3)


def test_server_to_client_over_udp_counts_malformed_packets_and_keeps_going():
    receiver = markers.MarkerReceiver()
    sender = markers.MarkerSender(port=receiver.port)
    try:
        sender.send(np.ones((3, 3)) * 0.5, [1, 1, 0])
        sender.sock.sendto(b"junk", sender.address)
        sender.sock.sendto(struct.pack("<12d", *([np.inf] * 12)), sender.address)
        sender.send(np.zeros((3, 3)), [0, 1, 0])
        got = []
        for _ in range(20):
            got += receiver.poll(0.1)
            if len(got) == 2 and receiver.rejected == 2:
                break
        assert len(got) == 2 and receiver.rejected == 2
        assert np.allclose(got[0].positions_m, 0.5) and got[1].visible.tolist() == [False, True, False]
        assert "non-finite" in receiver.last_error
    finally:
        sender.close()
        receiver.close()


def test_replay_from_a_file_sends_every_sample_and_the_file_reads_as_marker_columns(tmp_path):
    t = np.arange(10) / markers.RATE_HZ
    pos = np.random.default_rng(0).uniform(-1, 1, (10, 3, 3))
    vis = np.ones((10, 3), bool)
    vis[4, 1] = False
    path = markers.write_marker_csv(tmp_path / "arm.csv", t, pos, vis)
    table = read_csv_table(path)  # the biomechanics reader's columns: NAME_x, NAME_y, NAME_z in metres
    assert np.allclose(table["elbow_y"], pos[:, 1, 1], atol=1e-6)
    receiver = markers.MarkerReceiver()
    sender = markers.MarkerSender(port=receiver.port)
    try:
        assert markers.replay(path, sender, realtime=False) == 10
        got = []
        for _ in range(20):
            got += receiver.poll(0.1)
            if len(got) == 10:
                break
        assert len(got) == 10 and receiver.rejected == 0
        assert np.allclose([s.positions_m for s in got], pos, atol=1e-6)
        assert not got[4].visible[1]
    finally:
        sender.close()
        receiver.close()
    (tmp_path / "bad.csv").write_text("time_s,hand_x\n0,1\n")
    with pytest.raises(ValueError, match="missing column 'hand_y'"):
        markers.read_marker_csv(tmp_path / "bad.csv")


def test_listen_records_a_replayed_stream_that_compare_arm_reads(tmp_path):
    import subprocess
    import sys

    from studio.biomech.io import read_arm_csv
    from studio.cli import main

    t = np.arange(25) / markers.RATE_HZ
    pos = np.random.default_rng(1).uniform(-1, 1, (25, 3, 3))
    source = markers.write_marker_csv(tmp_path / "source.csv", t, pos, np.ones((25, 3), bool))
    out = tmp_path / "received.csv"
    listener = subprocess.Popen([sys.executable, "-m", "studio", "markers", "listen", "--port", "0", "-o", str(out),
                                 "--samples", "25", "--seconds", "60", "--json"], stdout=subprocess.PIPE, text=True)
    try:
        port = int(listener.stdout.readline().rsplit(":", 1)[1])
        sender = markers.MarkerSender(port=port)
        sender.sock.sendto(b"\x01" * 10, sender.address)  # malformed: counted, not fatal
        sender.close()
        assert main(["markers", "replay", str(source), "--to", f"127.0.0.1:{port}", "--fast"]) == 0
        report = __import__("json").loads(listener.communicate(timeout=60)[0])
    finally:
        listener.kill()
    assert report["samples"] == 25 and report["rejected"] == 1
    recording = read_arm_csv(out)
    assert np.allclose(recording.elbow, pos[:, 1], atol=1e-6)
    assert main(["markers", "replay", str(source), "--to", "nowhere"]) == 2
