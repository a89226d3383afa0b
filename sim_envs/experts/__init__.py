"""Experts for the door-open task: shared interface, exploration, oracle skill, episode runner."""

from sim_envs.experts.base import Expert, actions_to
from sim_envs.experts.door_skill import DoorSkillExpert, skill_viapoints
from sim_envs.experts.episode import EpisodeRecord, run_expert_episode
from sim_envs.experts.exploration import ExplorationExpert

__all__ = [
    "DoorSkillExpert",
    "EpisodeRecord",
    "Expert",
    "ExplorationExpert",
    "actions_to",
    "run_expert_episode",
    "skill_viapoints",
]
