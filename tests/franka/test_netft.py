"""The ATI Net F/T RDT client against a loopback fake of the sensor (tests/franka/fakes.py)."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from lerobot_robot_franka_seq2seq import NetFTConfig
from lerobot_robot_franka_seq2seq.netft import (
    CMD_START_REALTIME,
    CMD_STOP,
    RECORD,
    NetFTClient,
    NetFTError,
    pack_request,
    unpack_request,
)
from lerobot_robot_franka_seq2seq.wrench import NetFTWrench
from tests.franka.fakes import FakeArm, FakeNetFT


def _client(server: FakeNetFT, **kw) -> NetFTClient:
    return NetFTClient(NetFTConfig(host="127.0.0.1", port=server.port, **kw))


def test_wire_format_is_the_manuals():
    assert pack_request(CMD_START_REALTIME, 1) == bytes.fromhex("1234 0002 00000001")
    assert RECORD.size == 36
    assert unpack_request(bytes.fromhex("1234 0000 00000000")) == (CMD_STOP, 0)
    with pytest.raises(ValueError, match=re.escape("header is 0x4321, expected 0x1234")):
        unpack_request(bytes.fromhex("4321 0002 00000001"))


def test_reads_counts_as_newton_and_newton_metre(netft_server):
    netft_server.counts[:] = [1_000_000.0] * 3 + [500_000.0] * 3
    netft_server.wrench[:] = [1.5, -2.0, 10.0, 0.1, -0.2, 0.3]
    client = _client(netft_server, counts_per_torque=500_000.0)
    client.open()
    try:
        np.testing.assert_allclose(client.read_raw(), netft_server.wrench, atol=1e-6)
    finally:
        client.close()
    assert netft_server.requests[0] == (CMD_START_REALTIME, 1)
    # close stops the stream; the fake's thread takes the datagram in its own time (bounded wait)
    deadline = time.monotonic() + 2.0
    while netft_server.requests[-1] != (CMD_STOP, 0) and time.monotonic() < deadline:
        time.sleep(0.005)
    assert netft_server.requests[-1] == (CMD_STOP, 0)


def test_tare_removes_the_bias(netft_server):
    netft_server.wrench[:] = [0.5, 0.0, -4.0, 0.0, 0.02, 0.0]  # the tool's weight
    client = _client(netft_server, bias_samples=5)
    client.open()
    try:
        np.testing.assert_allclose(client.tare(), netft_server.wrench, atol=1e-6)
        netft_server.wrench[2] += 3.0  # contact
        np.testing.assert_allclose(client.wrench(), [0, 0, 3.0, 0, 0, 0], atol=1e-6)
    finally:
        client.close()


def test_error_status_is_raised_not_read(netft_server):
    client = _client(netft_server)
    client.open()
    netft_server.status = 0x80010000
    try:
        with pytest.raises(NetFTError, match=re.escape("reports status 0x80010000, expected 0")):
            client.read_raw()
    finally:
        client.close()


def test_silent_sensor_times_out_with_the_address(netft_server):
    netft_server.silent = True
    client = _client(netft_server, timeout_s=0.05)
    with pytest.raises(
        NetFTError, match=re.escape(f"no RDT answer from the Net F/T at 127.0.0.1:{netft_server.port}")
    ):
        client.open()
    client.close()


def test_netft_source_rotates_to_the_base_frame(netft_server):
    # Sensor x along EE y, lever arm 0.1 m along EE z; EE pointing down (fakes.HOME_QUATERNION).
    s = np.sqrt(0.5)
    cfg = NetFTConfig(
        host="127.0.0.1",
        port=netft_server.port,
        bias_samples=3,
        sensor_quaternion_in_ee=(s, 0.0, 0.0, s),
        sensor_position_in_ee=(0.0, 0.0, 0.1),
    )
    source = NetFTWrench(cfg)
    arm = FakeArm()
    source.open()
    try:
        source.tare([arm.read()])
        netft_server.wrench[:] = [2.0, 0, 0, 0, 0, 0]
        np.testing.assert_allclose(source.wrench(arm.read()), [0, -2.0, 0, -0.2, 0, 0], atol=1e-6)
    finally:
        source.close()
