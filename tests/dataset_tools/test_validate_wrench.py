"""`validate`'s wrench findings: a magnitude in other units, a force that never changes (a held value or an
untared offset), and the wrench frame the sidecar records (issue 27, validate)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from dataset_tools.validate import validate
from dataset_tools.writer import write_episodes

from .test_validate_physics import smooth_episode


def _with_wrench(wrench: np.ndarray) -> dict:
    ep = smooth_episode()
    ep["states"][:, :6] = wrench
    return ep


def _contact(T: int = 60, seed: int = 0) -> np.ndarray:
    """(T, 6) a plausible contact wrench: a push ramping to 20 N with sensor noise, a small torque."""
    rng = np.random.default_rng(seed)
    f = np.zeros((T, 6))
    f[:, 2] = -20.0 * np.clip(np.arange(T) / (T / 2) - 0.5, 0, 1)
    f[:, 3:] = 0.1 * f[:, [1, 2, 0]]
    return f + rng.normal(0, 0.2, (T, 6))


def _findings(root) -> list[str]:
    return [str(f) for f in validate(root, load_with_lerobot=False).findings]


def test_a_plausible_contact_wrench_has_no_finding(tmp_path):
    write_episodes(tmp_path / "ds", [_with_wrench(_contact())], fps=10)
    assert _findings(tmp_path / "ds") == []


def test_a_force_in_millinewtons_is_flagged_with_the_scale(tmp_path):
    w = _contact() * np.repeat([1000.0, 1.0], 3)  # force in mN, torque in N m
    write_episodes(tmp_path / "ds", [_with_wrench(w)], fps=10)
    (f,) = _findings(tmp_path / "ds")
    assert re.search(
        r"episode 0, row \d+, field 'observation.state\[0:3\]': force norm [\d.e+]+ N \(\d+ of 60", f
    )
    assert "likely cause: the force in other units (mN? set scale.force: 0.001 in convert's mapping)" in f


def test_a_torque_in_newton_millimetres_is_flagged(tmp_path):
    w = _contact() * np.repeat([1.0, 1000.0], 3)
    write_episodes(tmp_path / "ds", [_with_wrench(w)], fps=10)
    (f,) = _findings(tmp_path / "ds")
    assert "field 'observation.state[3:6]': torque norm" in f and "(N mm? set scale.torque: 0.001" in f


@pytest.mark.parametrize(
    ("noise", "cause"),
    [(0.0, "a held or filled value, not a measurement"), (0.02, "an offset the sensor was not tared for")],
)
def test_a_force_that_never_changes_is_flagged_with_its_likely_cause(tmp_path, noise, cause):
    w = np.zeros((60, 6))
    w[:, :3] = [3.0, -4.0, 12.0]  # |f| = 13 N, the whole episode
    w[:, :3] += np.random.default_rng(1).normal(0, noise, (60, 3))
    write_episodes(tmp_path / "ds", [_with_wrench(w)], fps=10)
    (f,) = _findings(tmp_path / "ds")
    assert "episode 0, row -, field 'observation.state[0:3]': force |f| = 13 N in every frame (std" in f
    assert f"likely cause: {cause}" in f


def _set_sidecar(root, **row) -> None:
    path = root / "meta" / "seq2seq_episodes.jsonl"
    rows = [json.loads(line) | row for line in path.read_text().splitlines()]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


@pytest.mark.parametrize(
    ("row", "said"),
    [
        (
            {"wrench_frame": "link_ft", "wrench_stored_in": "world", "wrench_transform": "none"},
            "the sidecar says the wrench is in frame 'link_ft' but stored as if in 'world' (no transform)",
        ),
        (
            {"wrench_frame": "link_ft"},
            "the sidecar says the wrench is in frame 'link_ft' and not that it was expressed in the base",
        ),
    ],
)
def test_a_wrench_the_sidecar_says_is_not_in_the_base_is_flagged(tmp_path, row, said):
    write_episodes(tmp_path / "ds", [_with_wrench(_contact())], fps=10)
    _set_sidecar(tmp_path / "ds", **row)
    (f,) = _findings(tmp_path / "ds")
    assert f"episode 0, row -, field 'wrench_frame': {said}, expected the wrench in the world/base frame" in f


@pytest.mark.parametrize(
    "row",
    [
        {"wrench_frame": "link_ft", "wrench_stored_in": "world", "wrench_transform": "/tf world -> link_ft"},
        {"wrench_frame": "world (assumed: the recording does not say)", "wrench_stored_in": "world"},
        {"wrench_frame": "base_link"},
    ],
)
def test_a_wrench_expressed_in_the_base_is_not_flagged(tmp_path, row):
    write_episodes(tmp_path / "ds", [_with_wrench(_contact())], fps=10)
    _set_sidecar(tmp_path / "ds", **row)
    assert _findings(tmp_path / "ds") == []
