"""Homing (Seq2SeqConfig.homing): a robot that starts away from where the chosen exploration started is
servoed there first, then explores exactly as the bank says; one that starts there is not homed at all.
Checked on a point-robot stand-in (exact numbers) and on the door with sim_envs.randomization "start"."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dataset_tools import schema
from lerobot_seq2seq.modeling_seq2seq import Seq2SeqPolicy
from tests.policy.conftest import build, small_config

FPS = 10


class PointRobot:
    """A stand-in whose pose follows the commanded target within one step: state = (0 wrench, pose,
    velocity = displacement * fps); with `settle` it covers half the remaining distance per step."""

    def __init__(self, start: np.ndarray, settle: bool = False) -> None:
        self.pose = start.astype(np.float64).copy()
        self.target = self.pose.copy()
        self.vel = np.zeros(6)
        self.settle = settle

    def state(self) -> torch.Tensor:
        return torch.from_numpy(np.concatenate([np.zeros(6), self.pose, self.vel]).astype(np.float32))

    def step(self, action: np.ndarray) -> None:
        self.target = self.target + action
        new = self.pose + (0.5 if self.settle else 1.0) * (self.target - self.pose)
        self.vel = (new - self.pose) * FPS
        self.pose = new


def run(policy, pre, robots: list[PointRobot], n: int) -> torch.Tensor:
    policy.reset()
    actions = []
    for _ in range(n):
        batch = pre({schema.OBS_STATE: torch.stack([r.state() for r in robots])})
        a = policy.select_action(batch)  # (B, 6)
        for r, a_b in zip(robots, a.numpy().astype(np.float64), strict=True):
            r.step(a_b)
        actions.append(a)
    return torch.stack(actions, dim=1)  # (B, n, 6)


def test_the_bank_carries_each_explorations_start_and_the_map_back_to_physical(
    tmp_path, synthetic_root, synthetic_episodes
):
    policy, pre, _ = build(small_config(), synthetic_root)
    want = np.stack([e["states"][0, schema.POSE_SLICE] for e in synthetic_episodes])  # (E, 6)
    np.testing.assert_array_equal(policy.bank_start.numpy(), want)
    states = torch.from_numpy(np.concatenate([e["states"] for e in synthetic_episodes]))  # (N, 18)
    back = pre({schema.OBS_STATE: states})[schema.OBS_STATE] * policy.state_scale + policy.state_loc
    torch.testing.assert_close(back, states, atol=1e-5, rtol=1e-5)
    assert policy.can_home()
    policy.save_pretrained(tmp_path / "ckpt")
    loaded = Seq2SeqPolicy.from_pretrained(tmp_path / "ckpt")
    assert torch.equal(loaded.bank_start, policy.bank_start) and loaded.can_home()
    assert torch.equal(loaded.state_loc, policy.state_loc)


@pytest.mark.slow
def test_a_robot_that_starts_where_the_exploration_did_is_not_homed(synthetic_root, synthetic_episodes):
    """Bit for bit the same actions as with homing off (the synthetic starts are the bank's, not at rest)."""
    policy, pre, _ = build(small_config(bank_seed=3), synthetic_root)
    policy.eval()
    start = synthetic_episodes[0]["states"][0, schema.POSE_SLICE]
    on = run(policy, pre, [PointRobot(start) for _ in range(3)], 20)
    assert policy.homing_steps.tolist() == [0, 0, 0]
    policy.config.homing = False
    policy._generator = torch.Generator().manual_seed(3)
    off = run(policy, pre, [PointRobot(start) for _ in range(3)], 20)
    assert torch.equal(on, off)


@pytest.mark.slow
def test_homing_servoes_to_the_start_then_explores_as_the_bank_says(synthetic_root, synthetic_episodes):
    cfg = small_config(bank_seed=3)
    policy, pre, _ = build(cfg, synthetic_root)
    policy.eval()
    start = synthetic_episodes[0]["states"][0, schema.POSE_SLICE].astype(np.float64)
    offsets = [np.zeros(6), np.array([0.004, -0.003, 0.002, 0.0, 0.0, 0.01]), np.r_[0.03, 0.0, 0.0, 0, 0, 0]]
    robots = [PointRobot(start + d) for d in offsets]
    n = 25
    actions = run(policy, pre, robots, n)
    # 0: already there. 1: one step there (within the 2 cm bound), one to see it at rest. 2: 3 cm takes two.
    assert policy.homing_steps.tolist() == [0, 2, 3]
    torch.testing.assert_close(actions[1, 0].double(), torch.from_numpy(-offsets[1]), atol=1e-6, rtol=0)
    torch.testing.assert_close(actions[1, 1], torch.zeros(6), atol=1e-7, rtol=0)  # waiting: not yet at rest
    choice = policy._state["choice"]
    for b, h in enumerate(policy.homing_steps.tolist()):
        T = int(policy.bank_lengths[choice[b]])
        torch.testing.assert_close(
            actions[b, h : h + T], policy.bank_actions[choice[b], :T]
        )  # the exploration
    # The plan of a homed robot is the plan of one that started there: same exploration, same readings.
    clean = [PointRobot(start) for _ in range(3)]
    policy._generator = torch.Generator().manual_seed(3)
    run(policy, pre, clean, n)
    assert torch.equal(policy._state["choice"], choice)
    home_obs = policy._state["obs"].clone()
    policy._generator = torch.Generator().manual_seed(3)
    run(policy, pre, [PointRobot(start + d) for d in offsets], n)

    def physical(obs: torch.Tensor) -> torch.Tensor:  # (B, T, 18) in m, rad, N (the synthetic z never moves)
        return obs * policy.state_scale + policy.state_loc

    torch.testing.assert_close(physical(policy._state["obs"]), physical(home_obs), atol=1e-6, rtol=0)


@pytest.mark.slow
def test_homing_gives_up_after_max_homing_steps_and_old_checkpoints_do_not_home(
    synthetic_root, synthetic_episodes
):
    policy, pre, _ = build(
        small_config(bank_seed=3, max_homing_steps=4, homing_tolerance=[1e-9, 1e-9]), synthetic_root
    )
    policy.eval()
    start = synthetic_episodes[0]["states"][0, schema.POSE_SLICE]
    run(policy, pre, [PointRobot(start + 0.01, settle=True)], 12)
    assert policy.homing_steps.tolist() == [4]  # never within 1e-9: explores after 4 steps anyway
    policy.bank_start.fill_(torch.nan)  # a checkpoint from before the bank carried its start poses
    assert not policy.can_home()
    run(policy, pre, [PointRobot(start + 0.01)], 3)
    assert policy.homing_steps.tolist() == [0]


def test_fine_tuning_keeps_the_new_datasets_map_and_the_checkpoints_bank(synthetic_root, distinct_root):
    """lerobot-train fine-tuning a checkpoint on another dataset standardises with that dataset's statistics:
    the map back to physical units and the augmentation's wrench scale must be that dataset's, the bank (and
    its starts) the checkpoint's."""
    old, _, _ = build(small_config(), synthetic_root)
    new, _, _ = build(small_config(exploration_bank_size=len(old.bank_lengths)), distinct_root)
    own_loc, own_scale = new.state_loc.clone(), new.state_scale.clone()
    own_wrench = new.model.wrench_scale.clone()  # the augmentation's physical -> standardised wrench
    assert not torch.allclose(own_scale, old.state_scale)  # the fixtures' statistics differ
    assert not torch.allclose(own_wrench, old.model.wrench_scale)
    old.bank_start.add_(1.0)
    new.load_state_dict(old.state_dict())
    assert torch.equal(new.state_loc, own_loc) and torch.equal(new.state_scale, own_scale)
    assert torch.equal(new.model.wrench_scale, own_wrench)
    assert torch.equal(new.bank_start, old.bank_start) and torch.equal(new.bank_actions, old.bank_actions)


@pytest.mark.parametrize("task", ["door_open", "snap_on"])
@pytest.mark.slow
def test_homing_on_a_task_with_start_pose_jitter(tmp_path, task):
    """A start-jittered robot is homed to the bank's start (within the tolerance, at rest) before its
    first exploration action; a robot that starts at home is not homed and acts as with homing off."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    import sim_envs
    from dataset_tools.record import record

    root = record(task, 2, tmp_path / task, seed=0, progress=False)
    meta = LeRobotDatasetMetadata(f"local/{task}", root=root)
    cfg = small_config(max_exploration_steps=30, max_skill_steps=40)
    policy = make_policy(cfg, ds_meta=meta)
    pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    policy.eval()
    tol_p, tol_r = cfg.homing_tolerance

    def episode(randomization: str, homing: bool, n: int = 12) -> tuple[list[np.ndarray], list[np.ndarray]]:
        env = sim_envs.get_task(task).make_env(randomization=randomization)
        obs, _ = env.reset(seed=10_003)
        policy.config.homing = homing
        policy.reset()
        policy._generator = torch.Generator().manual_seed(0)
        actions, poses = [], []
        for _ in range(n):
            a = policy.select_action(pre({schema.OBS_STATE: torch.from_numpy(obs)[None]}))[0].numpy()
            poses.append(obs[schema.POSE_SLICE].astype(np.float64))
            actions.append(a)
            obs, *_ = env.step(a)
        env.close()
        return actions, poses

    actions, poses = episode("start", True)
    h = int(policy.homing_steps[0])
    home = policy.bank_start[policy._state["choice"][0]].double().numpy()
    assert 1 <= h < cfg.max_homing_steps
    assert np.linalg.norm(poses[0][:3] - home[:3]) > tol_p  # it did start elsewhere
    assert np.linalg.norm(poses[h][:3] - home[:3]) <= tol_p  # ... and explores from the bank's start
    assert np.linalg.norm(poses[h][3:] - home[3:]) <= tol_r
    bank = policy.bank_actions[policy._state["choice"][0]].numpy()
    np.testing.assert_array_equal(np.stack(actions[h:]), bank[: len(actions) - h])
    clean_on, _ = episode("off", True)
    assert int(policy.homing_steps[0]) == 0
    clean_off, _ = episode("off", False)
    np.testing.assert_array_equal(np.stack(clean_on), np.stack(clean_off))
