"""The planar symmetry augmentation (issue 26, lever 3; lerobot_seq2seq/symmetry.py): the transform of every
quantity against the simulator's own geometry, the training option, and transformed expert episodes
replayed in the simulator at the transformed pose within the limits the module states."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dataset_tools import schema
from lerobot_seq2seq.configuration_seq2seq import Seq2SeqConfig
from lerobot_seq2seq.symmetry import (
    PlanarTransforms,
    transform_actions,
    transform_hidden,
    transform_poses,
    transform_relative,
    transform_states,
)
from sim_envs.experts.episode import EpisodeRecord, run_expert_episode
from sim_envs.robot import mat_to_rotvec, rotvec_to_mat
from sim_envs.tasks.registry import get_task
from sim_envs.tasks.snap_on import rail_to_world
from tests.policy.conftest import batch_of, build, small_config, training_dataset

R_REF = np.diag([1.0, -1.0, -1.0])  # both tasks' reference tool orientation: the tool pointing down


def one(dx: float, dy: float, dyaw_deg: float) -> PlanarTransforms:
    return PlanarTransforms(np.array([dx]), np.array([dy]), np.array([np.radians(dyaw_deg)]))


def rot_z(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def random_states(rng: np.random.Generator, n: int = 3, t: int = 9) -> np.ndarray:
    s = rng.normal(size=(n, t, schema.STATE_DIM))
    s[..., 6:9] = rng.normal([0.45, 0.0, 0.25], 0.05, size=(n, t, 3))
    s[..., 9:12] *= 0.2  # orientations near the reference, as in the tasks
    return s


def test_the_zero_transform_changes_nothing_and_a_turn_is_undone_by_its_opposite():
    rng = np.random.default_rng(0)
    states = random_states(rng)
    actions = rng.normal(0.0, 0.01, size=(3, 9, 6))
    zero = PlanarTransforms(np.zeros(3), np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(transform_states(states, zero), states, atol=1e-12)
    np.testing.assert_allclose(transform_actions(actions, states[:, 0, 6:12], zero), actions, atol=1e-12)
    turn = PlanarTransforms(np.zeros(3), np.zeros(3), np.radians([5.0, -12.0, 30.0]))
    back = PlanarTransforms(np.zeros(3), np.zeros(3), -turn.dyaw)
    np.testing.assert_allclose(transform_states(transform_states(states, turn), back), states, atol=1e-9)
    moved = transform_states(states, turn)
    assert np.abs(moved - states).max() > 0.01  # it does move things
    np.testing.assert_allclose(moved[:, 0, 6:9], states[:, 0, 6:9], atol=1e-12)  # about the start position


def test_the_pose_map_is_the_envs_orientation_coordinates_of_the_turned_tool():
    """r' must be the rotation vector of R_ref^T Rz(dyaw) R_ee: what the env reports for the turned tool."""
    rng = np.random.default_rng(1)
    poses = np.concatenate(
        [rng.normal([0.45, 0.0, 0.25], 0.05, (1, 6, 3)), rng.normal(0, 0.3, (1, 6, 3))], -1
    )
    tf = one(0.01, -0.02, 17.0)
    out = transform_poses(poses, np.array([[0.40, 0.01]]), tf)[0]  # (6, 6)
    for p, q in zip(poses[0], out, strict=True):
        turned = rot_z(tf.dyaw[0]) @ (R_REF @ rotvec_to_mat(p[3:]))
        np.testing.assert_allclose(q[3:], mat_to_rotvec(R_REF.T @ turned), atol=1e-9)
        c = np.array([0.40, 0.01, 0.0])
        np.testing.assert_allclose(
            q[:3], c + rot_z(tf.dyaw[0]) @ (p[:3] - c) + [0.01, -0.02, 0.0], atol=1e-12
        )
    wrong = transform_poses(poses, np.array([[0.40, 0.01]]), tf, up=(0.0, 0.0, 1.0))[0]
    assert np.abs(wrong[:, 3:] - out[:, 3:]).max() > 0.5  # the axis matters: +z of the tool is world -z


def test_actions_and_via_points_transform_consistently():
    rng = np.random.default_rng(2)
    start = np.concatenate([rng.normal([0.4, 0.0, 0.33], 0.01, (4, 3)), rng.normal(0, 0.05, (4, 3))], -1)
    actions = rng.normal(0.0, 0.01, size=(4, 20, 6))
    actions[:, 15:] = 0.0  # padding stays zero
    tf = PlanarTransforms(rng.uniform(-0.02, 0.02, 4), rng.uniform(-0.02, 0.02, 4), rng.uniform(-0.3, 0.3, 4))
    a2 = transform_actions(actions, start, tf)
    np.testing.assert_allclose(
        np.cumsum(a2, 1), transform_relative(np.cumsum(actions, 1), start, tf), atol=1e-12
    )
    assert np.all(a2[:, 15:] == 0.0)
    # a shift does not move targets relative to the start; a turn rotates their positions
    shift = PlanarTransforms(tf.dx, tf.dy, np.zeros(4))
    np.testing.assert_allclose(transform_actions(actions, start, shift), actions, atol=1e-12)
    for k in range(4):
        np.testing.assert_allclose(a2[k, :, :3], actions[k, :, :3] @ rot_z(tf.dyaw[k]).T, atol=1e-12)


def test_the_hidden_pose_moves_with_the_rail_it_describes():
    """Points of the rail (snap_on.rail_to_world) under the transformed hidden pose are the transformed
    points of the rail under the original one."""
    hidden = np.array([[0.50, 0.01, np.radians(4.0)]])
    pivot = np.array([[0.40, 0.0]])
    tf = one(0.012, -0.007, -9.0)
    local = np.array([[0.0, 0.0, 0.0], [0.02, 0.05, 0.0], [-0.017, -0.03, 0.0075]])  # (3, 3) rail frame
    before = rail_to_world(hidden[0], local)  # (3, 3)
    after = rail_to_world(transform_hidden(hidden, pivot, tf)[0], local)
    c = np.array([0.40, 0.0, 0.0])
    expected = c + (before - c) @ rot_z(tf.dyaw[0]).T + [0.012, -0.007, 0.0]
    np.testing.assert_allclose(after, expected, atol=1e-12)


def test_the_option_is_validated():
    assert Seq2SeqConfig().augment_planar == [0.0, 0.0, 0.0]  # off by default
    Seq2SeqConfig(augment_planar=[0.01, 0.01, 0.1])
    for bad in ([0.01, 0.01], [-0.01, 0.0, 0.0], [0.0, 0.0, float("inf")]):
        with pytest.raises(ValueError, match="augment_planar"):
            Seq2SeqConfig(augment_planar=bad)
    with pytest.raises(ValueError, match="augment_planar_up"):
        Seq2SeqConfig(augment_planar_up=[0.0, 0.0, 2.0])
    with pytest.raises(ValueError, match="oracle_weight > 0"):
        Seq2SeqConfig(augment_planar=[0.0, 0.0, 0.1], oracle_weight=1.0)


def test_training_sees_each_pair_transformed_and_evaluation_does_not(synthetic_root):
    cfg = small_config(
        augment_planar=[0.02, 0.02, 0.2], augment_wrench_noise=[0.0, 0.0], augment_wrench_scale=0.0
    )
    policy, pre, _ = build(cfg, synthetic_root)
    plain, _, _ = build(
        small_config(augment_wrench_noise=[0.0, 0.0], augment_wrench_scale=0.0), synthetic_root
    )
    plain.load_state_dict(policy.state_dict())
    batch = pre(batch_of(training_dataset(cfg, synthetic_root), list(range(0, 64, 4))))
    ep = policy._episodes(batch)
    B = ep.explore_obs.shape[0]
    # the identity gives the pairs back exactly as they were, in the model's (standardised) units
    same = policy._planar_augmented(ep, PlanarTransforms(np.zeros(B), np.zeros(B), np.zeros(B)))
    for name in ("explore_obs", "explore_act", "skill_prev", "skill_target"):
        torch.testing.assert_close(getattr(same, name), getattr(ep, name), atol=2e-5, rtol=1e-5)
    # a turn: the physical observations are symmetry.transform_states of the physical ones
    tf = PlanarTransforms(np.full(B, 0.01), np.full(B, -0.02), np.full(B, 0.1))
    turned = policy._planar_augmented(ep, tf)
    raw = policy._physical(ep.explore_obs).double().numpy()
    expect = torch.from_numpy(transform_states(raw, tf)).float()
    valid = ep.explore_mask
    torch.testing.assert_close(
        policy._physical(turned.explore_obs)[valid], expect[valid], atol=1e-4, rtol=1e-4
    )
    torch.manual_seed(3)
    aug = policy._planar_augmented(ep)
    # padding untouched, valid steps moved; the pair stays a pair: via-points = cumulated actions' frame
    pad = ~ep.explore_mask
    assert torch.equal(aug.explore_obs[pad], ep.explore_obs[pad])
    assert (aug.explore_obs[ep.explore_mask] - ep.explore_obs[ep.explore_mask]).abs().max() > 1e-3
    torch.manual_seed(3)
    again = policy._planar_augmented(ep)
    assert torch.equal(again.skill_target, aug.skill_target)  # drawn from torch's generator: seeded
    policy.train(), plain.train()
    torch.manual_seed(4)
    loss_aug = policy.forward(batch)[0]
    torch.manual_seed(4)
    loss_plain = plain.forward(batch)[0]
    assert not torch.equal(loss_aug, loss_plain)
    policy.eval(), plain.eval()
    assert torch.equal(policy.forward(batch)[0], plain.forward(batch)[0])  # no augmentation in evaluation


# ---- replayed in the simulator ----------------------------------------------------------------------------

LIMIT = np.array([0.02] * 3 + [0.05] * 3)  # the envs' action bound (m, rad per step)


def replay(env, rec: EpisodeRecord, tf: PlanarTransforms, up=(0.0, 0.0, -1.0)) -> tuple[bool, float, list]:
    """Reset `env` with the transformed object pose, servo the target to the transformed start, then send the
    transformed actions: (success, median position error to the transformed recording (m), info per step)."""
    start = rec.states[0, schema.POSE_SLICE].astype(np.float64)[None]  # (1, 6)
    states = transform_states(rec.states[None], tf, up)[0]  # (T, 18)
    actions = transform_actions(rec.actions[None], start, tf, up)[0]  # (T, 6)
    hidden = transform_hidden(rec.hidden_state[None], start[:, :2], tf)[0]
    obs, info = env.reset(seed=rec.seed, options={"hidden_state": hidden})
    goal = transform_poses(start[None], start[:, :2], tf, up)[0, 0]  # (6,)
    for _ in range(200):  # to the transformed start, then at rest
        obs, *_ = env.step(np.clip(goal - env.target_pose, -LIMIT, LIMIT).astype(np.float32))
        if np.abs(goal - env.target_pose).max() < 1e-9 and np.linalg.norm(obs[12:18]) < 1e-4:
            break
    errors, infos, success = [], [], False
    for t, a in enumerate(actions):
        errors.append(np.abs(obs[6:9] - states[t, 6:9]).max())
        obs, _, terminated, truncated, info = env.step(a.astype(np.float32))
        infos.append(info)
        success = success or bool(info["is_success"])
        if terminated or truncated:
            break
    return success, float(np.median(errors)), infos


@pytest.mark.slow
def test_transformed_snap_on_demonstrations_still_mount_the_socket():
    env = get_task("snap_on").env_class(max_episode_steps=400)  # room for the servo to the new start
    for seed, (dx, dy, dyaw) in ((3, (0.02, -0.02, 15.0)), (11, (-0.01, 0.015, -8.0))):
        rec = run_expert_episode(env, seed)
        assert rec.success
        ok, err, _ = replay(env, rec, one(dx, dy, dyaw))
        assert ok, (seed, dx, dy, dyaw)
        assert err < 1e-3, err  # the replayed path is the transformed recording's
        # the control: turning the orientation the wrong way round the tool's axis does not work
        ok_wrong, err_wrong, _ = replay(env, rec, one(dx, dy, dyaw), up=(0.0, 0.0, 1.0))
        assert not ok_wrong and err_wrong > err


@pytest.mark.slow
def test_transformed_door_demonstrations_open_the_door_as_far_within_the_stated_limits():
    env = get_task("door_open").env_class(max_episode_steps=400)
    rec = run_expert_episode(env, 2)
    assert rec.success
    ok, err, _ = replay(env, rec, one(0.05, -0.05, 0.0))  # a shift: the same episode
    assert ok and err < 1e-3
    _, err, infos = replay(env, rec, one(0.0, 0.0, 4.0))  # a turn: within 0.03 rad of the recorded opening
    assert err < 1e-3 and abs(infos[-1]["hinge_angle"] - rec.metrics["hinge_angle"][-1]) < 0.03
