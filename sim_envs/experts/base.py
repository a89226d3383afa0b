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


class PlannedExpert:
    """An expert that plans its whole action sequence at reset() and then plays it back (both of ours).

    Subclasses implement reset() and end it with `self._start(plan)` (a list of (6,) actions).
    """

    def __init__(self) -> None:
        self._start([])

    def _start(self, plan: list[np.ndarray]) -> None:
        self._plan, self._t = plan, 0

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        if self.done:
            raise RuntimeError(f"{type(self).__name__}.act called after done; call reset first")
        a = self._plan[self._t]
        self._t += 1
        return a.astype(np.float32)

    @property
    def done(self) -> bool:
        return self._t >= len(self._plan)

    @property
    def plan(self) -> np.ndarray:
        """The whole action sequence (T, 6) planned at reset."""
        return np.array(self._plan, dtype=np.float32)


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
