"""Configs of the RL baselines: which method is what (`MethodSpec`), and one run's settings (`RLConfig`).

The paper's baselines (Table I, Fig. 5), by their names there:

| method       | learner                   | observes         | demonstrations                    | start    |
|--------------|---------------------------|------------------|-----------------------------------|----------|
| `sac_mdp`    | SAC, MLP (stable-baselines3)| 18-D + e (oracle)| none                            | explored |
| `rmf_sac`    | recurrent SAC (Ni et al.) | 18-D + a_{t-1}   | none                              | home     |
| `rmf_td3`    | recurrent TD3 (Ni et al.) | 18-D + a_{t-1}   | none                              | home     |
| `rmf_il_sac` | recurrent SAC + BC term   | 18-D + a_{t-1}   | in replay + Q-filtered BC (Nair)  | home     |
| `rmf_il_td3` | recurrent TD3 + BC term   | 18-D + a_{t-1}   | in replay + Q-filtered BC (Nair)  | home     |
| `sqil`       | recurrent SAC, SQIL       | 18-D + a_{t-1}   | reward 1 for demo, 0 for agent    | home     |

start "home": the episode starts at the robot's home pose, the agent must explore by itself (the POMDP
baselines). start "explored": the task's scripted exploration expert runs first (inside reset), the agent
acts from where it ends: the role of the paper's SAC expert, which provided the skill demonstrations after a
human's exploration; it sees e, so exploring would teach it nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final, Literal

from sim_envs.tasks.registry import task_names

Algo = Literal["sac", "td3"]
Start = Literal["home", "explored"]
STARTS: Final = ("home", "explored")
REWARD_TYPES: Final = ("sparse", "dense")


@dataclass(frozen=True)
class MethodSpec:
    name: str
    label: str  # the paper's name
    algo: Algo
    recurrent: bool
    oracle: bool  # observes the hidden state e
    bc: bool  # behaviour-cloning term on the demonstrations (Nair et al. 2018)
    sqil: bool  # SQIL rewards (1 demo, 0 agent), the env's reward unused
    start: Start

    @property
    def uses_demos(self) -> bool:
        return self.bc or self.sqil


METHODS: Final = {
    m.name: m
    for m in (
        MethodSpec("sac_mdp", "SAC-MDP", "sac", False, True, False, False, "explored"),
        MethodSpec("rmf_sac", "RMF-RL(sac)", "sac", True, False, False, False, "home"),
        MethodSpec("rmf_td3", "RMF-RL(td3)", "td3", True, False, False, False, "home"),
        MethodSpec("rmf_il_sac", "RMF-RL-IL(sac)", "sac", True, False, True, False, "home"),
        MethodSpec("rmf_il_td3", "RMF-RL-IL(td3)", "td3", True, False, True, False, "home"),
        MethodSpec("sqil", "SQIL", "sac", True, False, False, True, "home"),
    )
}


def method_spec(name: str) -> MethodSpec:
    if name not in METHODS:
        raise ValueError(f"method={name!r}, expected one of {', '.join(METHODS)}")
    return METHODS[name]


@dataclass
class RLConfig:
    """One training run. Steps are interaction steps: agent actions sent to the env (the scripted
    exploration of a start "explored" is not counted)."""

    method: str
    task: str = "door_open"
    total_steps: int = 200_000
    seed: int = 0
    reward_type: str = "dense"  # the env's reward (SQIL replaces it by its own labels)
    start: str | None = None  # None: the method's (MethodSpec.start)
    n_envs: int = 1  # envs stepping together during collection
    # evaluation: every eval_every steps on eval_episodes held-out seeds (EVAL_SEED_BASE + eval_seed + j)
    eval_every: int = 10_000
    eval_episodes: int = 30
    eval_seed: int = 0
    final_episodes: int = 200  # the Table I evaluation at the end, on other held-out seeds
    final_eval_seed: int = 10_000
    eval_envs: int = 10
    # demonstrations (bc / sqil): the task's experts rolled out on seeds demo_seed, demo_seed + 1, ...
    demos: int = 50
    demo_seed: int = 0
    # optimisation
    gamma: float = 0.99
    lr: float = 3e-4
    tau: float = 0.005
    learning_starts: int = 5_000  # random actions before the first update
    updates_per_step: float = 1.0  # gradient updates per interaction step (the update-to-data ratio)
    batch_size: int = 256  # transitions per update (MLP)
    batch_episodes: int = 16  # whole episodes per update (recurrent; each up to 100 steps)
    buffer_size: int = 300_000  # transitions (MLP) / buffer_size // max_episode_steps episodes (recurrent)
    hidden: int = 256  # MLP width (two layers) of the actor and critic heads
    rnn_hidden: int = 128  # GRU size of the recurrent actor's and critic's history encoders
    bc_weight: float = 1.0  # weight of the BC term in the actor loss (rmf_il_*)
    q_filter: bool = True  # clone a demo action only where the critic rates it above the actor's (Nair)
    demo_fraction: float = 0.5  # share of the episodes of a batch drawn from the demonstrations
    # TD3
    exploration_noise: float = 0.1  # of the action range [-1, 1]
    policy_noise: float = 0.2
    noise_clip: float = 0.5
    policy_delay: int = 2
    # start-state curriculum (start "explored" only; envs.AgentObservation): over the first curriculum_steps
    # interaction steps, the explored start also plays k ~ U{0..K} steps of the task's oracle skill expert,
    # K falling linearly from curriculum_prefix to 0 (set at the start of every eval_every chunk); 0: off
    curriculum_steps: int = 0
    curriculum_prefix: int = 24  # K at step 0 (the door's and snap-on's skills take 29-39 steps)
    output_dir: str = "outputs/rl"
    threads: int = 1  # torch threads
    extra: dict[str, float] = field(default_factory=dict)  # free-form notes saved with the run

    def __post_init__(self) -> None:
        problems: list[str] = []
        if self.task not in task_names():
            problems.append(f"task={self.task!r}, expected one of {', '.join(task_names())}")
        if self.method not in METHODS:
            problems.append(f"method={self.method!r}, expected one of {', '.join(METHODS)}")
        if self.reward_type not in REWARD_TYPES:
            problems.append(f"reward_type={self.reward_type!r}, expected one of {REWARD_TYPES}")
        if self.start is not None and self.start not in STARTS:
            problems.append(f"start={self.start!r}, expected one of {STARTS} or None (the method's)")
        positive = (
            "total_steps", "n_envs", "eval_every", "eval_episodes", "final_episodes", "eval_envs",
            "batch_size", "batch_episodes", "buffer_size", "hidden", "rnn_hidden", "policy_delay", "threads",
        )  # fmt: skip
        problems += [f"{k}={getattr(self, k)}, expected >= 1" for k in positive if getattr(self, k) < 1]
        nonneg = ("seed", "eval_seed", "final_eval_seed", "demo_seed", "learning_starts", "demos",
                  "curriculum_steps", "curriculum_prefix")  # fmt: skip
        problems += [f"{k}={getattr(self, k)}, expected >= 0" for k in nonneg if getattr(self, k) < 0]
        if not 0.0 < self.gamma < 1.0:
            problems.append(f"gamma={self.gamma}, expected in (0, 1)")
        if not 0.0 < self.tau <= 1.0:
            problems.append(f"tau={self.tau}, expected in (0, 1]")
        if self.lr <= 0 or self.updates_per_step <= 0:
            problems.append(f"lr={self.lr}, updates_per_step={self.updates_per_step}: expected > 0")
        if not 0.0 < self.demo_fraction < 1.0:
            problems.append(f"demo_fraction={self.demo_fraction}, expected in (0, 1)")
        if self.bc_weight < 0 or min(self.exploration_noise, self.policy_noise, self.noise_clip) < 0:
            problems.append("bc_weight, exploration_noise, policy_noise, noise_clip: expected >= 0")
        if self.method in METHODS and METHODS[self.method].uses_demos and self.demos < 1:
            problems.append(
                f"method {self.method} learns from demonstrations: demos={self.demos}, expected >= 1"
            )
        if self.curriculum_steps > 0 and self.method in METHODS and self.start_mode != "explored":
            problems.append(
                f"curriculum_steps={self.curriculum_steps} needs start 'explored' (the skill expert plays "
                f"from where the exploration ends), got start {self.start_mode!r}: set start=explored or "
                "curriculum_steps=0"
            )
        if self.curriculum_steps > 0 and self.curriculum_prefix < 1:
            problems.append(f"curriculum_prefix={self.curriculum_prefix}, expected >= 1 with a curriculum")
        if problems:
            raise ValueError("RLConfig: " + "; ".join(problems))

    @property
    def spec(self) -> MethodSpec:
        return METHODS[self.method]

    @property
    def start_mode(self) -> str:
        return self.start if self.start is not None else self.spec.start

    def skill_prefix_at(self, steps: int) -> int:
        """K of the start-state curriculum after `steps` interaction steps (0 once it has ended, or off)."""
        if self.curriculum_steps == 0:
            return 0
        return round(self.curriculum_prefix * max(0.0, 1.0 - steps / self.curriculum_steps))
