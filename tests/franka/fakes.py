"""Test doubles behind the plugin's public interfaces: a kinematic arm (`Backend`) and a loopback ATI Net F/T
RDT server (UDP on 127.0.0.1, a free port, one thread; always closed by the fixtures)."""

from __future__ import annotations

import socket
import threading

import numpy as np

from lerobot_robot_franka_seq2seq.backend import RawState
from lerobot_robot_franka_seq2seq.netft import (
    CMD_START_REALTIME,
    CMD_STOP,
    REQUEST,
    pack_record,
    unpack_request,
)

HOME_POSITION = np.array([0.55, 0.0, 0.3])
HOME_QUATERNION = np.array([0.0, 1.0, 0.0, 0.0])  # (w, x, y, z): tool z pointing down, as a Panda's hand


class FakeArm:
    """A perfect tracker: the EE is at the last target on the next read. Set `twist`, `franka_wrench`,
    `errors` and `end_motion` from a test to play what a real arm would report."""

    def __init__(self) -> None:
        self.position = HOME_POSITION.copy()
        self.quaternion = HOME_QUATERNION.copy()
        self.twist = np.zeros(6)
        self.franka_wrench = np.zeros(6)
        self.errors = False
        self.connected = False
        self.tracking = False
        self.targets: list[tuple[np.ndarray, np.ndarray]] = []
        self.stops = 0
        self.recoveries = 0
        self.end_motion: str | None = None  # set: the tracker "ends by itself" with this error
        self.guiding = False
        self.homed = 0
        self.hand: list[np.ndarray] = []  # while guiding, each read moves the EE to the next position

    def connect(self) -> None:
        self.connected = True

    def close(self) -> None:
        self.connected = False

    def read(self) -> RawState:
        if self.guiding and self.hand:
            self.position = self.hand.pop(0)
        return RawState(
            self.position.copy(),
            self.quaternion.copy(),
            self.twist.copy(),
            self.franka_wrench.copy(),
            self.tracking,
        )

    def has_errors(self) -> bool:
        return self.errors

    def recover(self) -> None:
        self.errors = False
        self.recoveries += 1

    def start_tracking(self) -> None:
        self.tracking, self.guiding = True, False

    def start_guiding(self) -> None:
        self.tracking, self.guiding = True, True

    def set_target(self, position: np.ndarray, quaternion: np.ndarray) -> None:
        assert self.tracking, "set_target while not tracking"
        self.targets.append((position.copy(), quaternion.copy()))
        self.position, self.quaternion = position.copy(), quaternion.copy()

    def move_to(self, position: np.ndarray, quaternion: np.ndarray) -> None:
        self.tracking = self.guiding = False
        self.position, self.quaternion = position.copy(), quaternion.copy()
        self.homed += 1

    def stop(self) -> str | None:
        self.tracking = self.guiding = False
        self.stops += 1
        return None

    @property
    def is_tracking(self) -> bool:
        return self.tracking

    def motion_error(self) -> str | None:
        if self.end_motion is None or not self.tracking:
            return None
        self.tracking = False
        error, self.end_motion = self.end_motion, None
        return error


class FakeNetFT:
    """Answers RDT requests like a Net F/T: `sample_count` records of the current `wrench` (N, N m, sensor
    frame) in counts. `status` is the status word sent; `silent` drops requests (a dead sensor)."""

    def __init__(self, counts_per_force: float = 1_000_000.0, counts_per_torque: float = 1_000_000.0) -> None:
        self.counts = np.array([counts_per_force] * 3 + [counts_per_torque] * 3)
        self.wrench = np.zeros(6)
        self.status = 0
        self.silent = False
        self.requests: list[tuple[int, int]] = []
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._sock.settimeout(0.05)
        self.port = int(self._sock.getsockname()[1])
        self._seq = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self._sock.recvfrom(REQUEST.size + 8)
            except TimeoutError:
                continue
            except OSError:
                return
            command, count = unpack_request(data)
            self.requests.append((command, count))
            if self.silent or command == CMD_STOP or command != CMD_START_REALTIME:
                continue
            for _ in range(max(count, 1)):
                self._seq += 1
                counts = np.round(self.wrench * self.counts)
                self._sock.sendto(pack_record(self._seq, self._seq, self.status, counts), addr)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._sock.close()
