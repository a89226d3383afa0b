"""ATI Net F/T client: Raw Data Transfer (RDT) over UDP (ATI manual 9620-05-NET FT, "RDT interface").

Request (8 bytes, network byte order): uint16 header 0x1234, uint16 command, uint32 sample count.
Response record (36 bytes): uint32 rdt_sequence, uint32 ft_sequence, uint32 status, int32 Fx Fy Fz Tx Ty Tz
in counts; force = counts / counts_per_force (N), torque = counts / counts_per_torque (N m), in the sensor
frame about its origin. A non-zero status word is an error of the sensor (bit 31 set: see the manual's
status table) and is raised, never read as a wrench.

The client asks for one sample per read (command 2, count 1) and drops any late record of an earlier
request first, so a reading is never older than the request that asked for it. The bias (taring) is done
here, in the sensor frame, from the mean of `bias_samples` readings, not with the sensor's own bias command
(0x0042), so that what was subtracted is known and logged.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import struct
from typing import Final

import numpy as np

from lerobot_robot_franka_seq2seq.config_franka_seq2seq import NetFTConfig

logger = logging.getLogger(__name__)

RDT_HEADER: Final = 0x1234
CMD_STOP: Final = 0x0000
CMD_START_REALTIME: Final = 0x0002
REQUEST: Final = struct.Struct("!HHI")  # 8 bytes
RECORD: Final = struct.Struct("!III6i")  # 36 bytes


class NetFTError(RuntimeError):
    """The sensor did not answer, answered malformed data, or reported an error status."""


def pack_request(command: int, sample_count: int) -> bytes:
    return REQUEST.pack(RDT_HEADER, command, sample_count)


def unpack_request(data: bytes) -> tuple[int, int]:
    """(command, sample_count) of an RDT request; ValueError if it is not one."""
    if len(data) != REQUEST.size:
        raise ValueError(f"RDT request has {len(data)} bytes, expected {REQUEST.size}")
    header, command, count = REQUEST.unpack(data)
    if header != RDT_HEADER:
        raise ValueError(f"RDT request header is {header:#06x}, expected {RDT_HEADER:#06x}")
    return command, count


def pack_record(rdt_sequence: int, ft_sequence: int, status: int, counts: np.ndarray) -> bytes:
    return RECORD.pack(rdt_sequence, ft_sequence, status, *(int(c) for c in np.asarray(counts).reshape(6)))


class NetFTClient:
    """One Net F/T sensor. `open()`, then `tare()` at the start of an episode, then `wrench()` per step."""

    def __init__(self, config: NetFTConfig) -> None:
        self.config = config
        self._sock: socket.socket | None = None
        self._rdt_sequence = -1
        self.bias = np.zeros(6)  # (6,) sensor frame, N and N m

    @property
    def is_open(self) -> bool:
        return self._sock is not None

    def open(self) -> None:
        if self._sock is not None:
            return
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.settimeout(self.config.timeout_s)
        sock.connect((self.config.host, self.config.port))
        self._sock = sock
        self.read_raw()  # fail at open, not at the first step, when the sensor is unreachable

    def close(self) -> None:
        if self._sock is None:
            return
        with contextlib.suppress(OSError):  # the sensor may be gone; closing must still release the socket
            self._sock.send(pack_request(CMD_STOP, 0))
        self._sock.close()
        self._sock = None

    def _drain(self, sock: socket.socket) -> None:
        sock.setblocking(False)
        try:
            while True:
                sock.recv(RECORD.size)
        except (BlockingIOError, ConnectionRefusedError):
            pass
        finally:
            sock.settimeout(self.config.timeout_s)

    def read_raw(self) -> np.ndarray:
        """One fresh sample, sensor frame, un-tared: (6,) Fx Fy Fz (N), Tx Ty Tz (N m)."""
        sock = self._sock
        if sock is None:
            raise NetFTError("the Net F/T client is not open: call open() first")
        c = self.config
        self._drain(sock)
        sock.send(pack_request(CMD_START_REALTIME, 1))
        try:
            data = sock.recv(64)
        except (TimeoutError, ConnectionRefusedError) as exc:
            raise NetFTError(
                f"no RDT answer from the Net F/T at {c.host}:{c.port} within {c.timeout_s} s ({exc!r}): "
                "check the cable and address (the sensor's web page), and that RDT is enabled"
            ) from exc
        if len(data) != RECORD.size:
            raise NetFTError(
                f"RDT record from {c.host}:{c.port} has {len(data)} bytes, expected {RECORD.size}"
            )
        rdt_seq, _ft_seq, status, *counts = RECORD.unpack(data)
        if status != 0:
            raise NetFTError(
                f"Net F/T at {c.host}:{c.port} reports status {status:#010x}, expected 0: see the status "
                "word table in the ATI manual (bit 31: an error; a saturated gauge or a broken cable)"
            )
        self._rdt_sequence = rdt_seq
        scale = np.array([c.counts_per_force] * 3 + [c.counts_per_torque] * 3)  # (6,)
        return np.asarray(counts, dtype=np.float64) / scale  # (6,)

    def tare(self) -> np.ndarray:
        """Bias := the mean of `bias_samples` readings (the tool's weight at this pose); returns it."""
        samples = np.stack([self.read_raw() for _ in range(self.config.bias_samples)])  # (n, 6)
        self.bias = samples.mean(axis=0)
        logger.info("Net F/T tared: bias %s (N, N m, sensor frame)", np.round(self.bias, 3).tolist())
        return self.bias.copy()

    def wrench(self) -> np.ndarray:
        """(6,) tared wrench, sensor frame, about the sensor origin."""
        return self.read_raw() - self.bias
