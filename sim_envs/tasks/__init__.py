"""Task envs (thin: geometry, reset distribution, success)."""

from sim_envs.tasks.door_open import DoorOpenEnv

__all__ = ["DoorOpenEnv"]
