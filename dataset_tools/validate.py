"""Check a dataset against `schema`: every problem collected, then reported at once.

Checks: info.json features (keys, dtypes, shapes), every value finite, timestamps strictly increasing
and frame indices consecutive per episode, exploration then skill (both non-empty), hidden-state labels
present or absent consistently (feature and sidecar), the legacy episode context of older datasets (every
frame's equal to `schema.episode_context` of its episode, every episode fitting in it), the sidecar
agreeing with the data, and that `LeRobotDataset` itself loads the folder.

Physical sanity (`Report.findings`, from any source; each with its episode, frame and likely cause): the
rotation vector's continuity (a step above `MAX_ROTATION_STEP`, a norm within `NEAR_PI` of pi), the stored
linear velocity against the position's change at `fps` (a wrong time base), and the actions against the
pose (absolute poses stored as displacements, a unit scale), the wrench's magnitude (other units) and a force
that never changes (a held value or an untared offset), and the wrench frame the sidecar records (a finding
when it is not the base). Only gross inconsistencies are flagged: a check
judges only where the signals explain each other at some scale (correlation above `MIN_CORRELATION`), so
unrelated (e.g. random) data is not judged.

The data is read one file at a time (LeRobot keeps each episode in one data file), so memory is bounded by
one file whatever the number of episodes.

Letters: T = frames in an episode, L = context frames, C = context channels (26).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

from dataset_tools import schema
from dataset_tools.episode import phase_problems
from dataset_tools.errors import Problem, where
from dataset_tools.reader import data_files, file_context, load_info, stack
from dataset_tools.rotations import quat_conj, quat_mul, quat_to_rotvec, rotvec_to_quat

CONTEXT_CHANNEL_NAMES = (*schema.STATE_NAMES, *schema.ACTION_NAMES, "phase", "valid")  # (C,)

RATE_TOLERANCE: Final = 0.05  # the frames' median interval may be this share off 1 / fps
MAX_ROTATION_STEP: Final = 0.5  # rad: the most a rotation-vector coordinate set may move in one frame
NEAR_PI: Final = 0.2  # rad: a rotation-vector norm this close to pi is near its wrap-around
MIN_CORRELATION: Final = 0.9  # signals judged against each other only where they agree in shape
SCALE_TOLERANCE: Final = 1.5  # velocity vs the position's change: a fitted scale outside [1/1.5, 1.5]
MIN_SPEED: Final = 1e-3  # m/s (rms): slower episodes are not judged on velocity
MIN_TRAVEL: Final = 5e-3  # m (rms of p - p_0): smaller motions are not judged on actions
ACTION_SCALE_TOLERANCE: Final = 10.0  # cumsum(actions) vs the pose change: a scale outside [0.1, 10]
MAX_FORCE: Final = 500.0  # N: a force norm this high in 5% of an episode's frames is no contact task's
MAX_TORQUE: Final = 50.0  # N m: the same for the torque
MIN_OFFSET: Final = 1.0  # N: a force this far from zero that (almost) never changes is an offset
OFFSET_VARIATION: Final = 0.01  # ... when its spread (std of |f|) is below this share of |f|
BASE_FRAMES: Final = ("world", "base", "base_link", "map", "odom")  # a sidecar's frame names for the base


@dataclass
class EpisodeSummary:
    episode_index: int
    frames: int
    n_exploration: int
    n_skill: int
    success: bool | None
    hidden: bool
    problems: int = 0
    findings: int = 0


@dataclass
class Report:
    root: Path
    problems: list[Problem] = field(default_factory=list)
    findings: list[Problem] = field(default_factory=list)  # physical sanity, each with its likely cause
    episodes: list[EpisodeSummary] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """The dataset is well-formed and loads (what push, pull and training need); see `clean`."""
        return not self.problems

    @property
    def clean(self) -> bool:
        """Well-formed and no physical finding either."""
        return self.ok and not self.findings

    def table(self, max_rows: int = 50) -> str:
        head = f"{'episode':>7} {'frames':>6} {'explore':>7} {'skill':>5} {'success':>7} {'hidden':>6} status"
        lines = [head, "-" * len(head)]
        for s in self.episodes[:max_rows]:
            succ = "?" if s.success is None else ("yes" if s.success else "no")
            status = _counts(s.problems, s.findings) or "ok"
            lines.append(
                f"{s.episode_index:>7} {s.frames:>6} {s.n_exploration:>7} {s.n_skill:>5} {succ:>7} "
                f"{'yes' if s.hidden else 'no':>6} {status}"
            )
        if len(self.episodes) > max_rows:
            lines.append(f"... {len(self.episodes) - max_rows} more episode(s)")
        n = sum(s.frames for s in self.episodes)
        lines.append(
            f"{len(self.episodes)} episode(s), {n} frame(s): "
            + (_counts(len(self.problems), len(self.findings)) or "OK")
        )
        return "\n".join(lines)


def _counts(problems: int, findings: int) -> str:
    """'2 problem(s), 1 finding(s)', leaving out a zero count ('' for none)."""
    return ", ".join(f"{n} {what}(s)" for n, what in ((problems, "problem"), (findings, "finding")) if n)


def _feature_problems(info: dict[str, Any], meta: str) -> list[Problem]:
    out = []
    feats = info.get("features", {})
    expected = schema.features(with_hidden_state=True)
    for key in schema.missing_keys(list(feats)):
        out.append(
            Problem(
                message=f"missing feature; expected {expected[key]['dtype']} {expected[key]['shape']}",
                **where(meta, "-", "-", key),
            )
        )
    for key in (*schema.REQUIRED_KEYS, *schema.OPTIONAL_KEYS, schema.CONTEXT):
        if key not in feats:
            continue
        got = feats[key]
        shape = tuple(got.get("shape", ()))
        if key == schema.CONTEXT:  # legacy, any L >= 1 frames: the shape says which
            try:
                exp = schema.context_feature(schema.context_frames_of(shape))
                exp_shape = str(tuple(exp["shape"]))
            except ValueError:
                exp, exp_shape = {"dtype": "float32"}, f"(L * {schema.CONTEXT_CHANNELS},) with L >= 1 frames"
        else:
            exp = expected[key]
            exp_shape = str(tuple(exp["shape"]))
        if got.get("dtype") != exp["dtype"] or str(shape) != exp_shape:
            out.append(
                Problem(
                    message=f"{got.get('dtype')} {shape}, expected {exp['dtype']} {exp_shape}",
                    **where(meta, "-", "-", key),
                )
            )
    if info.get("codebase_version") != "v3.0":
        out.append(
            Problem(
                message=f"codebase_version {info.get('codebase_version')!r}, expected 'v3.0'",
                **where(meta, "-", "-", "codebase_version"),
            )
        )
    return out


def _context_problems(
    ctx: np.ndarray, arrays: dict[str, np.ndarray], L: int, file: str, episode: int, frames: np.ndarray
) -> list[Problem]:
    """ctx (T, L * C): the episode's stored contexts; `arrays` its checked (T, .) columns; `frames` (T,)
    their frame indices. Every row must be `schema.episode_context` of the episode."""
    T = len(ctx)
    if T > L:
        return [
            Problem(
                message=f"{T} frames, more than the {L} the legacy episode context holds: expected at most "
                f"{L} frames per episode; the policy does not read the column: copy the dataset without it "
                "(`seq2seq-dataset strip-context SRC --root DST`)",
                **where(file, episode, "-", schema.CONTEXT),
            )
        ]
    if any(k not in arrays for k in (schema.OBS_STATE, schema.ACTION, schema.PHASE)):
        return []  # already reported: nothing to compare with
    want = schema.episode_context(
        arrays[schema.OBS_STATE].astype(np.float32),
        arrays[schema.ACTION].astype(np.float32),
        arrays[schema.PHASE].astype(np.float32),
        L,
    )  # (L * C,)
    diff = ctx != want  # (T, L * C); NaN never equals
    bad = np.flatnonzero(diff.any(axis=1))
    if not bad.size:
        return []
    r = int(bad[0])
    j = int(np.flatnonzero(diff[r])[0])
    t, c = divmod(j, schema.CONTEXT_CHANNELS)
    return [
        Problem(
            message=f"context row {t} '{CONTEXT_CHANNEL_NAMES[c]}' is {float(ctx[r, j]):.8g}, expected "
            f"{float(want[j]):.8g}: every frame's context must be its episode's frames "
            f"(schema.episode_context); {bad.size} of {T} frame(s) differ; the policy does not read the "
            "legacy column: copy the dataset without it (`seq2seq-dataset strip-context SRC --root DST`)",
            **where(file, episode, int(frames[r]), schema.CONTEXT),
        )
    ]


def _episode_problems(
    g: Any,
    i: int,
    data_file: str,
    dims: dict[str, int],
    fps: float,
    context: np.ndarray | None,
    context_frames: int | None,
) -> tuple[list[Problem], int, int, list[Problem]]:
    """Every problem of one episode's frames `g` (sorted by frame_index), its phase lengths, and its
    physical findings."""
    P: list[Problem] = []
    T = len(g)
    arrays: dict[str, np.ndarray] = {}
    for key, dim in dims.items():
        try:
            a = stack(g[key]).astype(np.float64)
        except Exception as e:
            P.append(
                Problem(
                    message=f"cannot stack values ({e}), expected {dim} numbers per frame",
                    **where(data_file, i, "-", key),
                )
            )
            continue
        if a.shape != (T, dim):
            P.append(
                Problem(message=f"shape {a.shape}, expected ({T}, {dim})", **where(data_file, i, "-", key))
            )
            continue
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        if bad.size:
            r = int(g["frame_index"].iloc[int(bad[0])])
            P.append(
                Problem(
                    message=f"non-finite value {a[bad[0]][~np.isfinite(a[bad[0]])][0]}, expected "
                    "finite numbers",
                    **where(data_file, i, r, key),
                )
            )
            continue
        arrays[key] = a
    fi = g["frame_index"].to_numpy()
    if not np.array_equal(fi, np.arange(T)):
        P.append(
            Problem(
                message=f"frame_index {fi[:5].tolist()}..., expected 0..{T - 1}",
                **where(data_file, i, "-", "frame_index"),
            )
        )
    ts = g["timestamp"].to_numpy(dtype=np.float64)
    back = np.flatnonzero(np.diff(ts) <= 0)
    if back.size:
        r = int(back[0]) + 1
        P.append(
            Problem(
                message=f"timestamp {ts[r]} after {ts[r - 1]}, expected strictly increasing",
                **where(data_file, i, r, "timestamp"),
            )
        )
    elif T and abs(ts[0]) > 1e-4:
        P.append(
            Problem(message=f"first timestamp {ts[0]}, expected 0", **where(data_file, i, 0, "timestamp"))
        )
    elif T > 1 and np.max(np.abs(np.diff(ts) - 1.0 / fps)) > 1e-3:
        P.append(
            Problem(
                message=f"timestamps not spaced 1/fps = {1 / fps:.4f} s" + _spacing_cause(ts, fps),
                **where(data_file, i, "-", "timestamp"),
            )
        )
    if context is not None and context_frames is not None:
        P += _context_problems(context, arrays, context_frames, data_file, i, fi)
    n_e = n_s = 0
    if schema.PHASE in arrays:
        p = arrays[schema.PHASE][:, 0]
        P.extend(phase_problems(p, data_file, i))
        n_e, n_s = int((p == schema.PHASE_EXPLORATION).sum()), int((p == schema.PHASE_SKILL).sum())
    if schema.HIDDEN_STATE in arrays:
        h = arrays[schema.HIDDEN_STATE]
        if not np.allclose(h, h[:1]):
            P.append(
                Problem(
                    message="hidden state changes within the episode, expected one label per episode",
                    **where(data_file, i, "-", schema.HIDDEN_STATE),
                )
            )
    F: list[Problem] = []
    if schema.OBS_STATE in arrays and schema.ACTION in arrays:
        F = physical_findings(arrays[schema.OBS_STATE], arrays[schema.ACTION], fps, data_file, i)
    return P, n_e, n_s, F


def _spacing_cause(ts: np.ndarray, fps: float) -> str:
    """The likely cause when the frames' median interval is more than `RATE_TOLERANCE` off 1 / fps."""
    med = float(np.median(np.diff(ts)))
    if abs(med * fps - 1.0) <= RATE_TOLERANCE:
        return " (some intervals differ: a gap or jitter in the stored timestamps)"
    return (
        f": the median interval is {med:.6f} s ({1 / med:.3f} Hz), {abs(med * fps - 1):.0%} off; likely "
        f"cause: info.json's fps ({fps:g}) is not the rate the frames were stored at"
    )


def _rotation_findings(r: np.ndarray, file: str, episode: int) -> list[Problem]:
    """r (T, 3): rotation vectors of R_ref^T R. A step above `MAX_ROTATION_STEP` (a wrap at pi, or a
    rotation too fast for the rate) and a norm within `NEAR_PI` of pi, first frame of each, with the count."""
    out: list[Problem] = []
    at = "observation.state[9:12]"
    norm = np.linalg.norm(r, axis=1)  # (T,)
    near = np.flatnonzero(norm > np.pi - NEAR_PI)
    if near.size:
        k = int(near[0])
        out.append(
            Problem(
                message=f"rotation-vector norm {norm[k]:.3f} rad, "
                f"{f'within {NEAR_PI:g} rad of' if norm[k] < np.pi + NEAR_PI else 'above'} pi, expected "
                f"orientations well below pi from R_ref ({near.size} frame(s)); likely cause: orientation "
                "near pi from the reference, where the rotation vector wraps by 2 pi: set "
                "reference_quaternion (convert's mapping) to the tool's usual orientation, e.g. the first "
                "pose",
                **where(file, episode, k, at),
            )
        )
    if r.shape[0] < 2:
        return out
    step = np.linalg.norm(np.diff(r, axis=0), axis=1)  # (T - 1,)
    big = np.flatnonzero(step > MAX_ROTATION_STEP)
    if big.size:
        k = int(big[0])
        q0, q1 = rotvec_to_quat(r[k : k + 2])  # (4,), (4,)
        turn = float(np.linalg.norm(quat_to_rotvec(quat_mul(quat_conj(q0[None]), q1[None]))[0]))  # rad
        cause = (
            f"the rotation vector wrapped at pi (|r| {norm[k]:.3f} -> {norm[k + 1]:.3f} rad) while the tool "
            f"turned {turn:.3f} rad: set reference_quaternion to the tool's usual orientation"
            if turn < step[k] / 2
            else f"the tool turned {turn:.3f} rad in one frame: too fast for the rate, or bad orientation "
            "samples (check quaternion_order / the orientation columns)"
        )
        out.append(
            Problem(
                message=f"rotation vector moved {step[k]:.3f} rad in one frame, expected at most "
                f"{MAX_ROTATION_STEP:g} ({big.size} such frame(s)); likely cause: {cause}",
                **where(file, episode, k + 1, at),
            )
        )
    return out


def _fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(correlation, scale) of y ~ scale * x over every value (x, y (T, D))."""
    xx, yy, xy = float(np.sum(x * x)), float(np.sum(y * y)), float(np.sum(x * y))
    if xx == 0.0 or yy == 0.0:
        return 0.0, 0.0
    return xy / np.sqrt(xx * yy), xy / xx


def _motion_findings(
    states: np.ndarray, actions: np.ndarray, fps: float, file: str, episode: int
) -> list[Problem]:
    """The stored velocity against the position's change at `fps`, the actions against the pose."""
    out: list[Problem] = []
    T = states.shape[0]
    p, v = states[:, 6:9], states[:, 12:15]  # (T, 3) m, m/s
    if T >= 3 and np.sqrt(np.mean(np.sum(v * v, axis=1))) > MIN_SPEED:
        dp = np.gradient(p, axis=0) * fps  # (T, 3) m/s if the frames are 1 / fps apart
        corr, scale = _fit(v, dp)
        if corr > MIN_CORRELATION and not 1 / SCALE_TOLERANCE <= scale <= SCALE_TOLERANCE:
            out.append(
                Problem(
                    message=f"the position changes {scale:.3g} x as fast as the stored velocity says at "
                    f"fps {fps:g} (fit over the episode, correlation {corr:.2f}), expected about 1x; likely "
                    f"cause: frames recorded at about {fps / scale:.3g} Hz stored as {fps:g} fps (e.g. a "
                    "table with timestamps converted before convert kept its measured rate: convert it "
                    "again), or the velocity in other units than the position (scale.linear_velocity)",
                    **where(file, episode, "-", "observation.state[12:15]"),
                )
            )
    a = actions[:, :3]  # (T, 3) m
    travel = p - p[:1]  # (T, 3)
    size = float(np.median(np.linalg.norm(p, axis=1)))  # m
    off = float(np.median(np.linalg.norm(a - p, axis=1)))  # m
    if T >= 2 and size > MIN_TRAVEL and off < 0.1 * size:
        out.append(
            Problem(
                message=f"actions equal the position within {off:.3g} m (median, |position| {size:.3g} m), "
                "expected per-step displacements of the target; likely cause: absolute target poses "
                "stored as actions: map the commanded pose as 'target:' "
                "(convert then takes its per-step difference)",
                **where(file, episode, "-", schema.ACTION),
            )
        )
    elif T >= 3 and np.sqrt(np.mean(np.sum(travel * travel, axis=1))) > MIN_TRAVEL:
        corr, scale = _fit(travel, np.cumsum(a, axis=0))
        if corr > MIN_CORRELATION and not 1 / ACTION_SCALE_TOLERANCE <= scale <= ACTION_SCALE_TOLERANCE:
            out.append(
                Problem(
                    message=f"the actions add up to {scale:.3g} x the position change they command (fit of "
                    f"cumsum(action) to the position, correlation {corr:.2f}), expected about 1x; likely "
                    "cause: the actions in other units than the pose (scale.action_position)",
                    **where(file, episode, "-", schema.ACTION),
                )
            )
    return out


def _wrench_findings(w: np.ndarray, file: str, episode: int) -> list[Problem]:
    """w (T, 6): the stored wrench (N, N m). A magnitude no contact task has in 5% of the frames (other
    units), and a force that stays at one non-zero value (a held value, or an offset nobody removed)."""
    out: list[Problem] = []
    for part, v, limit, unit, small, key, at in (
        ("force", w[:, :3], MAX_FORCE, "N", "mN", "force", "observation.state[0:3]"),
        ("torque", w[:, 3:], MAX_TORQUE, "N m", "N mm", "torque", "observation.state[3:6]"),
    ):
        norm = np.linalg.norm(v, axis=1)  # (T,)
        q95 = float(np.quantile(norm, 0.95)) if norm.size else 0.0
        if q95 > limit:
            k = int(np.flatnonzero(norm > limit)[0])
            out.append(
                Problem(
                    message=f"{part} norm {norm[k]:.4g} {unit} ({int((norm > limit).sum())} of {norm.size} "
                    f"frame(s) above {limit:g} {unit}, 95th percentile {q95:.4g}), expected a contact {part} "
                    f"below {limit:g} {unit}; likely cause: the {part} in other units ({small}? set "
                    f"scale.{key}: 0.001 in convert's mapping) or raw sensor counts (apply the sensor's "
                    "calibration)",
                    **where(file, episode, k, at),
                )
            )
    f = np.linalg.norm(w[:, :3], axis=1)  # (T,)
    level, spread = (float(np.median(f)), float(np.std(f))) if f.size else (0.0, 0.0)
    if f.size >= 10 and level > MIN_OFFSET and spread <= OFFSET_VARIATION * level:
        cause = (
            "a held or filled value, not a measurement (the wrench stream stopped or is missing: check the "
            "mapping's wrench columns / topic)"
            if spread == 0.0
            else "an offset the sensor was not tared for (bias it before recording, or subtract the "
            "unloaded reading), a steady load such as the tool's weight without gravity compensation, or a "
            "force the controller held on purpose (a steady push: then the log has no contact to learn from)"
        )
        out.append(
            Problem(
                message=f"force |f| = {level:.4g} N in every frame (std {spread:.3g} N over {f.size} "
                f"frames), expected a measured force that varies with contact; likely cause: {cause}",
                **where(file, episode, "-", "observation.state[0:3]"),
            )
        )
    return out


def physical_findings(
    states: np.ndarray, actions: np.ndarray, fps: float, file: str, episode: int
) -> list[Problem]:
    """Every physical-sanity finding of one episode: states (T, 18), actions (T, 6) as stored."""
    return (
        _wrench_findings(states[:, :6], file, episode)
        + _rotation_findings(states[:, 9:12], file, episode)
        + _motion_findings(states, actions, fps, file, episode)
    )


def wrench_frame_findings(row: dict[str, Any], file: str, episode: int) -> list[Problem]:
    """The wrench's frame the sidecar records (convert's `wrench_frame`, `wrench_stored_in`,
    `wrench_transform`): a finding when it says the wrench is not in the base frame."""
    frame, stored = row.get("wrench_frame"), row.get("wrench_stored_in")
    how = row.get("wrench_transform", "none")
    if not isinstance(frame, str) or "(assumed" in frame:
        return []
    if stored is None and frame.strip("/") not in BASE_FRAMES:
        said = f"the sidecar says the wrench is in frame '{frame}' and not that it was expressed in the base"
    elif stored is not None and stored != frame and how == "none":
        said = (
            f"the sidecar says the wrench is in frame '{frame}' but stored as if in '{stored}' (no transform)"
        )
    else:
        return []
    return [
        Problem(
            message=f"{said}, expected the wrench in the world/base frame; likely cause: a sensor-frame "
            "wrench stored untransformed: convert again with the frame's transform (tf, "
            "`wrench_frame: tool`, or `sensor_in_tool`)",
            **where(file, episode, "-", "wrench_frame"),
        )
    ]


def validate(root: str | Path, load_with_lerobot: bool = True) -> Report:
    import pyarrow.parquet as pq

    root = Path(root)
    rep = Report(root)
    P = rep.problems
    meta = str(root / "meta" / "info.json")
    try:
        info = load_info(root)
    except (FileNotFoundError, ValueError) as e:
        P.append(Problem(message=f"{e}", **where(meta)))
        return rep
    P += _feature_problems(info, meta)
    if P:
        return rep
    context_frames = None
    if schema.CONTEXT in info["features"]:
        context_frames = schema.context_frames_of(info["features"][schema.CONTEXT]["shape"])
    files = data_files(root)
    if not files:
        P.append(
            Problem(
                message="no data files, expected data/chunk-*/file-*.parquet (was the dataset finalized?)",
                **where(root / "data"),
            )
        )
        return rep
    fps = float(info["fps"])
    side = {int(r["episode_index"]): r for r in schema.read_episode_sidecar(root)}
    has_hidden_feat = schema.HIDDEN_STATE in info["features"]
    dims = {schema.OBS_STATE: schema.STATE_DIM, schema.ACTION: schema.ACTION_DIM, schema.PHASE: 1}
    if has_hidden_feat:
        dims[schema.HIDDEN_STATE] = schema.HIDDEN_DIM
    file_of: dict[int, str] = {}  # episode -> its data file
    for f in files:
        data_file = str(f)
        try:
            names = [c for c in pq.read_schema(f).names if c != schema.CONTEXT]
            df = pq.read_table(f, columns=names).to_pandas()
        except Exception as e:
            P.append(
                Problem(
                    message=f"cannot read the data file ({type(e).__name__}: {e}), expected a readable "
                    "parquet file (was the dataset finalized?)",
                    **where(data_file),
                )
            )
            continue
        context = None  # (n, L * C) in df's row order
        if context_frames is not None:
            try:
                context = file_context(f, context_frames * schema.CONTEXT_CHANNELS)[1]
            except Exception as e:
                P.append(
                    Problem(
                        message=f"cannot read the episode context ({type(e).__name__}: {e})",
                        **where(data_file, "-", "-", schema.CONTEXT),
                    )
                )
        for ep_idx, g in df.groupby("episode_index", sort=True):
            i = int(str(ep_idx))
            if i in file_of:
                P.append(
                    Problem(
                        message=f"episode also in {file_of[i]}, expected each episode in one data file",
                        **where(data_file, i, "-", "episode_index"),
                    )
                )
                continue
            file_of[i] = data_file
            g = g.sort_values("frame_index")
            ctx = None if context is None else context[g.index.to_numpy()]
            probs, n_e, n_s, finds = _episode_problems(g, i, data_file, dims, fps, ctx, context_frames)
            rep.findings += finds
            row = side.get(i)
            if side and row is None:
                probs.append(
                    Problem(
                        message="episode missing from the sidecar", **where(root / schema.EPISODES_SIDECAR, i)
                    )
                )
            if row is not None:
                frame_finds = wrench_frame_findings(row, str(root / schema.EPISODES_SIDECAR), i)
                rep.findings += frame_finds
                finds = finds + frame_finds
                for k, v in (("n_exploration", n_e), ("n_skill", n_s)):
                    if k in row and int(row[k]) != v:
                        probs.append(
                            Problem(
                                message=f"sidecar says {row[k]}, the data has {v}",
                                **where(root / schema.EPISODES_SIDECAR, i, "-", k),
                            )
                        )
            P += probs
            rep.episodes.append(
                EpisodeSummary(
                    i,
                    len(g),
                    n_e,
                    n_s,
                    None if row is None else bool(row.get("success", True)),
                    has_hidden_feat or (row is not None and row.get("hidden_state") is not None),
                    len(probs),
                    len(finds),
                )
            )
    rep.episodes.sort(key=lambda e: e.episode_index)
    if int(info.get("total_episodes", -1)) != len(file_of):
        P.append(
            Problem(
                message=f"info.json says {info.get('total_episodes')} episodes, the data has {len(file_of)}",
                **where(meta, "-", "-", "total_episodes"),
            )
        )
    if side:
        labelled = [r.get("hidden_state") is not None for r in side.values()]
        if any(labelled) and not all(labelled):
            P.append(
                Problem(
                    message="hidden-state labels present for some episodes and absent for others, "
                    "expected all or none",
                    **where(root / schema.EPISODES_SIDECAR, "-", "-", "hidden_state"),
                )
            )
        if has_hidden_feat and not all(labelled):
            P.append(
                Problem(
                    message="the dataset has the hidden-state feature but the sidecar lacks labels",
                    **where(root / schema.EPISODES_SIDECAR, "-", "-", "hidden_state"),
                )
            )
        extra = sorted(set(side) - set(file_of))
        if extra:
            P.append(
                Problem(
                    message=f"sidecar lists episodes {extra[:10]} that the data lacks",
                    **where(root / schema.EPISODES_SIDECAR),
                )
            )
    if load_with_lerobot and not P:
        try:
            from lerobot.datasets.lerobot_dataset import LeRobotDataset

            ds = LeRobotDataset(info.get("repo_id") or f"local/{root.name}", root=root, video_backend="pyav")
            _ = ds[0]
        except Exception as e:
            P.append(
                Problem(message=f"LeRobotDataset cannot load it ({type(e).__name__}: {e})", **where(root))
            )
    return rep
