"""Bring timestamped streams onto one control clock (docs/dataset-format.md, "Multi-rate streams").

A stream is a sequence of samples with their own, strictly increasing times (a 1 kHz wrench, a 100 Hz pose,
a 10 Hz commanded pose). `control_clock` puts one clock over the part of the episode every stream covers;
each field is then brought onto it by the method its meaning asks for:

| method    | for                                  | value at tick t_k                                       |
|-----------|--------------------------------------|---------------------------------------------------------|
| `linear`  | position, velocity                   | linear interpolation between the samples around t_k     |
| `lowpass` | wrench (any stream with lowpass_hz)  | zero-phase Butterworth low-pass, then `linear`          |
| `slerp`   | orientations (unit quaternions)      | spherical linear interpolation, the shorter arc         |
| `hold`    | commanded pose, phase, success       | the last sample at or before t_k (zero-order hold)      |
| `sum`     | actions (target displacements)       | the sum of the actions stamped in (t_{k-1}, t_k]        |

Letters: N = samples of a stream, K = ticks of the control clock, D = values per sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

import numpy as np

from dataset_tools.errors import Problem, where
from dataset_tools.rotations import normalize, quat_conj, quat_mul, quat_to_rotvec

Method = Literal["linear", "lowpass", "slerp", "hold", "sum"]
METHODS: Final[tuple[str, ...]] = ("linear", "lowpass", "slerp", "hold", "sum")

BUTTER_ORDER: Final = (
    4  # per pass; sosfiltfilt runs it forwards and backwards (zero phase, order 8 in effect)
)
DEFAULT_CUTOFF_FRACTION: Final = 0.25  # default low-pass cutoff = 0.25 * target fps (half its Nyquist)
DEFAULT_MAX_GAP_PERIODS: Final = 2.0  # default max_gap = 2 control periods
RATE_TOLERANCE: Final = 0.95  # a stream's own rate may be 5% below the target (jitter) before it is refused
TIME_TOLERANCE: Final = 1e-6  # s: a sample stamped within 1 us after a tick counts as at the tick (rounding)


@dataclass(frozen=True)
class Signal:
    """One field's samples on its stream's clock, and where they came from (for messages)."""

    times: np.ndarray  # (N,) s
    values: np.ndarray  # (N, D)
    stream: str
    file: str
    episode: str
    field: str

    def err(self, message: str, row: int | None = None) -> Problem:
        at = "-" if row is None else f"{row} (t={self.times[row]:.6f} s)"
        return Problem(
            message=f"stream '{self.stream}': {message}", **where(self.file, self.episode, at, self.field)
        )

    @property
    def span(self) -> tuple[float, float]:
        return float(self.times[0]), float(self.times[-1])

    @property
    def rate(self) -> float:
        """The stream's own rate (Hz): 1 / the median sample interval (robust to jitter and a few gaps)."""
        return float(1.0 / np.median(np.diff(self.times)))


def signal_problems(s: Signal, fps: float, max_gap: float | None) -> list[Problem]:
    """Time going back, a gap longer than `max_gap` (s), a target rate above the stream's own rate."""
    t = s.times
    if t.shape[0] < 2:
        return [s.err(f"{t.shape[0]} sample(s), expected at least 2 to bring it onto a clock")]
    dt = np.diff(t)  # (N - 1,)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        r = int(back[0]) + 1
        return [
            s.err(
                f"time goes back (or repeats): {t[r]:.6f} s after {t[r - 1]:.6f} s at row {r - 1}, "
                f"expected strictly increasing timestamps ({back.size} such step(s) in the stream)",
                r,
            )
        ]
    if s.rate < RATE_TOLERANCE * fps:  # (then every interval is a "gap" too: not listed again)
        return [
            s.err(
                f"own rate {s.rate:.3f} Hz (median interval), below the target {fps:g} Hz: expected a "
                f"target rate (--fps / fps) of at most {s.rate:.3f} Hz, or a faster recording of this stream"
            )
        ]
    gap = max_gap if max_gap is not None else DEFAULT_MAX_GAP_PERIODS / fps
    long = np.flatnonzero(dt > gap + TIME_TOLERANCE)
    if long.size:
        r = int(long[0])
        return [
            s.err(
                f"gap of {dt[r]:.6f} s between t={t[r]:.6f} s and t={t[r + 1]:.6f} s, more than max_gap "
                f"{gap:.6f} s ({long.size} such gap(s)): raise max_gap for this stream in the mapping if the "
                "gap is expected, or cut the episode",
                r,
            )
        ]
    return []


@dataclass(frozen=True)
class Coverage:
    """What the common clock keeps of an episode: its streams span [first, last] s, every stream covers
    [start, end]; `late` started last, `early` ended first."""

    first: float
    last: float
    start: float
    end: float
    late: str
    early: str

    @property
    def head(self) -> float:
        """s dropped at the start (before every stream has started)."""
        return self.start - self.first

    @property
    def tail(self) -> float:
        """s dropped at the end (after the first stream has ended)."""
        return self.last - self.end

    @property
    def share(self) -> float:
        """Dropped share of the episode's span."""
        span = self.last - self.first
        return (self.head + self.tail) / span if span > 0 else 0.0

    def describe(self) -> str:
        head = (
            f"{self.head:.3f} s dropped at the start ('{self.late}' started last)"
            if self.head > TIME_TOLERANCE
            else "nothing dropped at the start"
        )
        tail = (
            f"{self.tail:.3f} s at the end ('{self.early}' ended first, {self.end - self.first:.3f} s after "
            "the first sample)"
            if self.tail > TIME_TOLERANCE
            else "nothing at the end"
        )
        return (
            f"streams cover {max(self.end - self.start, 0.0):.3f} s of the episode's "
            f"{self.last - self.first:.3f} s: {head}, {tail}"
        )


def coverage(signals: list[Signal]) -> Coverage:
    """Where each stream starts and ends against the episode's whole span (the common clock's trim)."""
    late = max(signals, key=lambda s: s.span[0])
    early = min(signals, key=lambda s: s.span[1])
    return Coverage(
        first=min(s.span[0] for s in signals),
        last=max(s.span[1] for s in signals),
        start=late.span[0],
        end=early.span[1],
        late=late.stream,
        early=early.stream,
    )


def control_clock(
    signals: list[Signal], fps: float, file: str, episode: str
) -> tuple[np.ndarray, list[Problem]]:
    """Ticks t_k = t_0 + k / fps, k = 0..K-1, over [max of first samples, min of last samples]: the part of
    the episode every stream covers. (K,) s, and a problem if that overlap holds fewer than 2 ticks."""
    start = max(s.span[0] for s in signals)
    end = min(s.span[1] for s in signals)
    K = int(np.floor((end - start) * fps + 1e-6)) + 1 if end >= start else 0
    if K < 2:
        streams: dict[str, list[Signal]] = {}
        for s in signals:
            streams.setdefault(s.stream, []).append(s)
        spans = ", ".join(
            f"'{name}' ({', '.join(x.field for x in group)}) {group[0].span[0]:.6f}..{group[0].span[1]:.6f} s"
            for name, group in streams.items()
        )
        return np.zeros(0), [
            Problem(
                message=f"streams do not overlap for 2 control periods ({2 / fps:g} s): {spans}; expected "
                f"every stream to cover a common interval (from {start:.6f} s to {end:.6f} s here)",
                **where(file, episode, "-", "streams"),
            )
        ]
    return start + np.arange(K) / fps, []  # (K,)


def _bracket(t: np.ndarray, clock: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each tick the index i of the sample at or before it (t_i <= t_k < t_{i+1}) and the fraction."""
    i = np.clip(np.searchsorted(t, clock, side="right") - 1, 0, t.shape[0] - 2)  # (K,)
    w = np.clip((clock - t[i]) / (t[i + 1] - t[i]), 0.0, 1.0)  # (K,)
    return i, w


def linear(t: np.ndarray, v: np.ndarray, clock: np.ndarray) -> np.ndarray:
    """(N, D) on (N,) -> (K, D): linear interpolation (clamped to the first/last sample outside)."""
    i, w = _bracket(t, clock)
    return v[i] * (1.0 - w)[:, None] + v[i + 1] * w[:, None]  # (K, D)


def hold(t: np.ndarray, v: np.ndarray, clock: np.ndarray) -> np.ndarray:
    """(N, D) -> (K, D): the last sample at or before each tick (the first sample before it starts)."""
    i = np.clip(np.searchsorted(t, clock + TIME_TOLERANCE, side="right") - 1, 0, t.shape[0] - 1)  # (K,)
    return v[i]  # (K, D)


def bin_sum(t: np.ndarray, v: np.ndarray, clock: np.ndarray) -> np.ndarray:
    """(N, D) -> (K, D): row 0 sums the samples at or before t_0, row k those in (t_{k-1}, t_k].

    For actions (target displacements) this keeps sum(a) = the total displacement up to the last tick."""
    c = np.concatenate([np.zeros((1, v.shape[1])), np.cumsum(v, axis=0)])  # (N + 1, D)
    i = np.searchsorted(t, clock + TIME_TOLERANCE, side="right")  # (K,) samples at or before t_k
    total = c[i]  # (K, D)
    return np.diff(total, axis=0, prepend=np.zeros((1, v.shape[1])))  # (K, D)


def continuous_quaternions(q: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions with signs flipped so that consecutive ones are on the same hemisphere."""
    q = normalize(q)  # (N, 4)
    dots = np.einsum("nd,nd->n", q[1:], q[:-1])  # (N - 1,)
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])  # (N,)
    return q * flips[:, None]


def slerp(t: np.ndarray, q: np.ndarray, clock: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz quaternions -> (K, 4): spherical linear interpolation, the shorter arc."""
    q = continuous_quaternions(q)  # (N, 4)
    i, w = _bracket(t, clock)
    a, b = q[i], q[i + 1]  # (K, 4)
    cos = np.clip(np.einsum("kd,kd->k", a, b), -1.0, 1.0)  # (K,) >= 0 after the sign fix
    theta = np.arccos(cos)  # (K,)
    small = theta < 1e-8
    s = np.sin(np.where(small, 1.0, theta))  # (K,)
    wa = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / s)  # (K,)
    wb = np.where(small, w, np.sin(w * theta) / s)  # (K,)
    return normalize(a * wa[:, None] + b * wb[:, None])  # (K, 4)


def orientation_at(t: np.ndarray, q: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(N,) times and (N, 4) wxyz orientations -> (M, 4) at times `at`: slerp, held beyond the ends; a
    single sample (e.g. a static transform) everywhere."""
    if t.shape[0] == 1:
        return np.repeat(normalize(q), at.shape[0], axis=0)  # (M, 4)
    return slerp(t, q, at)  # (M, 4)


def lowpass(t: np.ndarray, v: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """Anti-aliasing before decimation: (N, D) -> (N, D) filtered samples, at the same times.

    A Butterworth low-pass of order `BUTTER_ORDER` with cutoff `cutoff_hz`, designed for the stream's own
    rate (1 / its median interval), run forwards and backwards over the samples (`scipy.signal.sosfiltfilt`:
    zero phase, so contact events are not delayed; gain 1/2 at the cutoff, about -48 dB at twice it). The
    samples are filtered as they are, taken as evenly spaced: re-gridding them first would itself alias the
    content near the stream's Nyquist frequency, which is what the filter is there to remove; sensor jitter
    only warps the filter's time axis by that jitter. The ends are padded by odd reflection over
    2 / cutoff_hz seconds (scipy's default of 27 samples leaves a visible edge transient at 1 kHz)."""
    from scipy.signal import butter, sosfiltfilt

    rate = float(1.0 / np.median(np.diff(t)))
    sos = butter(BUTTER_ORDER, cutoff_hz, btype="low", fs=rate, output="sos")
    pad = max(3 * (2 * len(sos) + 1), int(np.ceil(2.0 * rate / cutoff_hz)))
    return sosfiltfilt(sos, v, axis=0, padtype="odd", padlen=min(pad, t.shape[0] - 1))  # (N, D)


def resample(
    s: Signal, method: Method, clock: np.ndarray, fps: float, cutoff_hz: float | None = None
) -> np.ndarray:
    """The signal's values at the ticks (K, D). `lowpass` filters only a stream faster than `fps` (one at
    the target rate is not decimated) with `cutoff_hz` (default `DEFAULT_CUTOFF_FRACTION * fps`)."""
    t, v = s.times, s.values
    if method == "slerp":
        return slerp(t, v, clock)
    if method == "hold":
        return hold(t, v, clock)
    if method == "sum":
        return bin_sum(t, v, clock)
    if method == "lowpass" and s.rate > fps / RATE_TOLERANCE:
        v = lowpass(t, v, cutoff_hz if cutoff_hz is not None else DEFAULT_CUTOFF_FRACTION * fps)
    return linear(t, v, clock)


# ── derived signals ──────────────────────────────────────────────────────────────────────────────────


def linear_velocity(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(N, 3) positions -> (N, 3) velocities: central differences inside, one-sided at the ends."""
    return np.gradient(p, t, axis=0)  # (N, 3)


def angular_velocity(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N, 4) world orientations (wxyz) -> (N, 3) world-frame angular velocities (rad/s):
    w_i = rotvec(q_{i+1} conj(q_{i-1})) / (t_{i+1} - t_{i-1}), one-sided at the ends."""
    q = continuous_quaternions(q)  # (N, 4)
    lo = np.concatenate([[0], np.arange(q.shape[0] - 2), [q.shape[0] - 2]])  # (N,)
    hi = np.concatenate([[1], np.arange(2, q.shape[0]), [q.shape[0] - 1]])  # (N,)
    delta = quat_to_rotvec(quat_mul(q[hi], quat_conj(q[lo])))  # (N, 3) world-frame rotation
    return delta / (t[hi] - t[lo])[:, None]  # (N, 3)
