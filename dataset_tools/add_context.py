"""Upgrade a dataset recorded before `observation.context` existed: a copy with the episode context.

The copy has the same episodes (frames, tasks, hidden-state labels) and the same sidecars
(meta/seq2seq_episodes.jsonl, meta/seq2seq_info.json, the latter noting the upgrade under `add_context`);
only `observation.context` is (re)built, from each episode's own frames. Written atomically like every tool.
"""

from __future__ import annotations

import json
from pathlib import Path

from dataset_tools import schema
from dataset_tools.errors import Problem, raise_if, where
from dataset_tools.reader import load_info, read_episodes
from dataset_tools.writer import check_target, write_episodes


def add_context(
    src: str | Path,
    out: str | Path,
    context_frames: int = schema.CONTEXT_FRAMES,
    overwrite: bool = False,
    progress: bool = False,
) -> Path:
    """Write a copy of the dataset `src` to `out` with an L = `context_frames` episode context.

    A source that already has one gets it rebuilt with the new L; `out` may be `src` itself with
    `overwrite` (everything is read before the atomic write). Video/image features cannot be carried (the
    copy is rewritten from the numeric columns) and are refused, as is any episode longer than L."""
    src, out = Path(src), Path(out)
    check_target(out.absolute(), overwrite)  # out == src with overwrite: an in-place upgrade (read first)
    info = load_info(src)
    media = [k for k, ft in info["features"].items() if ft.get("dtype") in ("image", "video")]
    raise_if(
        [
            Problem(
                message=f"{ft} feature: add-context copies numeric columns only, expected a dataset "
                "without images or videos",
                **where(src / "meta" / "info.json", "-", "-", k),
            )
            for k, ft in ((k, info["features"][k]["dtype"]) for k in media)
        ],
        f"cannot add a context to {src}",
    )
    side_info: dict = {}
    if (src / schema.DATASET_SIDECAR).is_file():
        side_info = json.loads((src / schema.DATASET_SIDECAR).read_text())
    side_info.pop("format_version", None)  # written again by the writer
    eps = read_episodes(src)
    had = info["features"].get(schema.CONTEXT)
    side_info["add_context"] = {
        "source": str(src),
        "context_frames": context_frames,
        "source_context_frames": None if had is None else schema.context_frames_of(had["shape"]),
    }
    return write_episodes(
        out,
        eps,
        fps=int(info["fps"]),
        task=(eps[0].task if eps else None) or schema.DEFAULT_TASK,
        repo_id=str(side_info.get("repo_id") or f"local/{out.name}"),
        overwrite=overwrite,
        with_hidden_state=schema.HIDDEN_STATE in info["features"],
        robot_type=info.get("robot_type") or schema.ROBOT_TYPE,
        dataset_info=side_info,
        progress=progress,
        context_frames=context_frames,
    )
