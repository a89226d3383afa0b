"""The expert interface shared by scripted experts and, later, a teleoperating person."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Expert(Protocol):
    """An expert produces actions (6,) for the env; the env clips them to the action bounds.

    reset(obs, info, rng) is called once at the start of the expert's phase with the current observation
    and info; act(obs, info) returns the next action; `done` turns True when the expert has nothing more
    to do (the caller stops asking for actions then).
    """

    def reset(self, obs: np.ndarray, info: dict[str, Any], rng: np.random.Generator) -> None: ...

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray: ...

    @property
    def done(self) -> bool: ...


def actions_to(start: np.ndarray, waypoints: list[np.ndarray], max_step: np.ndarray) -> list[np.ndarray]:
    """Straight-line target moves through `waypoints` (each (6,)) from `start` (6,), each segment split into
    the fewest equal steps whose per-axis size stays within `max_step` (6,). Returns a list of actions (6,)
    whose running sum lands exactly on every waypoint."""
    actions: list[np.ndarray] = []
    cur = np.asarray(start, dtype=np.float64).copy()
    for wp in waypoints:
        delta = np.asarray(wp, dtype=np.float64) - cur
        n = max(1, int(np.ceil(float(np.max(np.abs(delta) / max_step)) - 1e-9)))
        actions.extend([delta / n] * n)
        cur = np.asarray(wp, dtype=np.float64).copy()
    return actions
