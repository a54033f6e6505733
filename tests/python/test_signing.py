"""MAVLink 2 signing with pymavlink's own signing support (docs/mavlink.md "Signing").

The vehicle starts with --signing-key; a pymavlink client that signs with the same key
commands it, one that does not sign (or signs with another key) is ignored, a replayed
signed frame is rejected, and the key changes only by a signed SETUP_SIGNING.
"""

from __future__ import annotations

import os
import socket
import sys
import time

import pytest
from pymavlink import mavutil

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sitl_process import SitlProcess, free_udp_port  # noqa: E402

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(32 * [0x55])


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Client:
    """A pymavlink connection on its own UDP port, vehicle started to send there."""

    def __init__(self, tmp_path, key_file):
        self.port = free_udp_port()
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{self.port}", source_system=255, source_component=190
        )
        self.vehicle = SitlProcess(
            gcs_port=self.port,
            speed=1,
            extra_args=("--signing-key", str(key_file), "--tcp", str(free_tcp_port())),
            log_root=str(tmp_path / "logs"),
        ).start()
        hb = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=20)
        assert hb is not None, "no heartbeat from the signing vehicle"
        self.conn.mav.srcSystem = 255

    def sign(self, key: bytes) -> None:
        # allow_unsigned_callback=None: our side rejects unsigned frames too.
        self.conn.setup_signing(key, sign_outgoing=True)

    def unsign(self) -> None:
        self.conn.disable_signing()

    def arm_ack(self, timeout: float = 2.0):
        self.conn.mav.command_long_send(
            1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
        )
        return self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=timeout)

    def mode_ack(self, main: int, sub: int, timeout: float = 2.0):
        self.conn.mav.command_long_send(
            1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0, 1, main, sub, 0, 0, 0, 0
        )
        return self.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=timeout)

    def heartbeat_mode(self) -> int:
        hb = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb is not None
        return hb.custom_mode

    def close(self) -> None:
        self.vehicle.stop()
        self.conn.close()


@pytest.fixture
def client(tmp_path):
    key_file = tmp_path / "signing.key"
    key_file.write_bytes(KEY)
    c = Client(tmp_path, key_file)
    try:
        yield c
    finally:
        c.close()


def test_telemetry_is_signed_and_unsigned_commands_are_ignored(client):
    # Telemetry carries a signature (incompatibility flag 1).
    client.sign(KEY)
    msg = client.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
    assert msg is not None
    assert msg.get_signed(), "the vehicle signs what it sends"
    client.unsign()
    assert client.arm_ack() is None, "an unsigned command gets no answer"
    client.sign(OTHER_KEY)
    assert client.arm_ack() is None, "a command signed with another key gets no answer"


def test_signed_commands_work(client):
    client.sign(KEY)
    ack = client.mode_ack(4, 3)  # AUTO.LOITER
    assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
    assert client.heartbeat_mode() == (4 << 16) | (3 << 24)


def test_replayed_signed_frame_is_rejected(client):
    client.sign(KEY)
    # Capture the bytes of a signed DO_SET_MODE(POSCTL) as they go out.
    sent = []
    orig = client.conn.write

    def tap(buf):
        sent.append(bytes(buf))
        return orig(buf)

    client.conn.write = tap
    ack = client.mode_ack(3, 0)  # POSCTL
    client.conn.write = orig
    assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
    assert client.heartbeat_mode() == 3 << 16
    ack = client.mode_ack(4, 3)  # LOITER, freshly signed
    assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
    # Replaying the POSCTL frame (same timestamp) must not switch back.
    for frame in sent:
        client.conn.write(frame)
    ack = client.conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.5)
    assert ack is None, "a replayed frame is not answered"
    time.sleep(0.5)
    assert client.heartbeat_mode() == (4 << 16) | (3 << 24)


def test_key_changes_only_by_signed_setup_signing(client, tmp_path):
    new_key = bytes(32 * [0x42])
    # Unsigned SETUP_SIGNING: ignored, the old key still works.
    client.unsign()
    client.conn.mav.setup_signing_send(1, 1, list(new_key), 0)
    time.sleep(0.5)
    client.sign(KEY)
    ack = client.mode_ack(4, 3)
    assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
    # Signed SETUP_SIGNING: the new key replaces the old one, and is saved.
    client.conn.mav.setup_signing_send(1, 1, list(new_key), 0)
    time.sleep(0.5)
    assert client.mode_ack(3, 0) is None, "the old key no longer works"
    client.sign(new_key)
    ack = client.mode_ack(3, 0)
    assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
    saved = (tmp_path / "signing.key").read_text().strip()
    assert saved == new_key.hex()
