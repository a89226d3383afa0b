"""Door-open env benchmark: throughput against raw mj_step, expert episodes, expert and blind success.

Run (from the repo root):
    MUJOCO_GL=egl .venv/bin/python bench/bench_env.py --episodes 200 --robustness-steps 10000

Prints env control steps/s and physics steps/s next to raw mj_step on the same model in the same run
(the anchor), their ratio, seconds per expert episode, expert success over N random poses with a 95% Wilson
interval, the blind baseline (the skill planned at the nominal cabin pose) and a robustness run of random
actions at the action bounds (no NaN, no MuJoCo warning).
"""

from __future__ import annotations

import argparse
import math
import time

import mujoco
import numpy as np

from sim_envs.base_env import ACTION_HIGH, N_SUBSTEPS
from sim_envs.experts import DoorSkillExpert, run_expert_episode
from sim_envs.tasks.door_open import NOMINAL_CABIN, DoorOpenEnv


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval for k successes out of n."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def bench_throughput(env: DoorOpenEnv, control_steps: int) -> dict[str, float]:
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    actions = rng.uniform(-1, 1, (control_steps, 6)) * ACTION_HIGH * 0.3
    t0 = time.perf_counter()
    for k, a in enumerate(actions):
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset(seed=k)
    t_env = time.perf_counter() - t0
    m, d = env.model, env.data
    n_phys = control_steps * N_SUBSTEPS
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(n_phys):
        mujoco.mj_step(m, d)
    t_raw = time.perf_counter() - t0
    env.reset(seed=0)
    t0 = time.perf_counter()
    env._substeps(n_phys)  # controller + physics only, no observation / bookkeeping
    t_ctrl = time.perf_counter() - t0
    return {
        "env_control_steps_per_s": control_steps / t_env,
        "env_physics_steps_per_s": n_phys / t_env,
        "controller_physics_steps_per_s": n_phys / t_ctrl,
        "raw_mj_step_per_s": n_phys / t_raw,
        "ratio_env_to_raw": t_raw / t_env,
        "ratio_controller_to_raw": t_raw / t_ctrl,
    }


def robustness(env: DoorOpenEnv, steps: int, seed: int = 0) -> dict[str, int]:
    rng = np.random.default_rng(seed)
    done = nan = warn = unstable = 0
    while done < steps:
        env.reset(seed=int(rng.integers(1 << 30)))
        for _ in range(env.max_episode_steps):
            obs, _, term, trunc, info = env.step(rng.choice([-1.0, 1.0], size=6) * ACTION_HIGH)
            done += 1
            nan += int(not np.all(np.isfinite(obs)))
            warn += int(np.sum(env.data.warning.number))
            unstable += int(info["sim_unstable"])
            if term or trunc or done >= steps:
                break
    return {"steps": done, "nan_obs": nan, "mujoco_warnings": warn, "unstable": unstable}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--blind-episodes", type=int, default=200)
    parser.add_argument("--control-steps", type=int, default=500)
    parser.add_argument("--robustness-steps", type=int, default=10_000)
    parser.add_argument(
        "--seed0", type=int, default=10_000, help="first episode seed (episodes use seed0 + i)"
    )
    args = parser.parse_args()

    env = DoorOpenEnv()
    tp = bench_throughput(env, args.control_steps)
    for k, v in tp.items():
        print(f"{k:32s} {v:12.2f}")

    t0 = time.perf_counter()
    records = [run_expert_episode(env, args.seed0 + i) for i in range(args.episodes)]
    t_ep = (time.perf_counter() - t0) / max(1, args.episodes)
    k = sum(r.success for r in records)
    lo, hi = wilson(k, args.episodes)
    steps = np.mean([len(r) for r in records])
    force = np.mean([r.contact_force.max() for r in records])
    print(
        f"expert success                   {k}/{args.episodes} = {k / args.episodes:.3f} "
        f"(95% Wilson [{lo:.3f}, {hi:.3f}])"
    )
    print(
        f"seconds per expert episode       {t_ep:.3f} (mean {steps:.1f} control steps, "
        f"mean peak contact force {force:.1f} N)"
    )
    failed = [(r.seed, np.round(r.hidden_state, 3).tolist()) for r in records if not r.success]
    if failed:
        print(f"expert failures                  {failed}")

    blind = DoorSkillExpert(assumed_hidden_state=NOMINAL_CABIN)
    kb = sum(run_expert_episode(env, args.seed0 + i, skill=blind).success for i in range(args.blind_episodes))
    lo, hi = wilson(kb, args.blind_episodes)
    print(
        f"blind success (nominal-pose skill) {kb}/{args.blind_episodes} = {kb / args.blind_episodes:.3f} "
        f"(95% Wilson [{lo:.3f}, {hi:.3f}])"
    )

    if args.robustness_steps > 0:
        t0 = time.perf_counter()
        rb = robustness(env, args.robustness_steps)
        print(f"robustness (random bound actions) {rb} in {time.perf_counter() - t0:.1f} s")
        if rb["nan_obs"] or rb["mujoco_warnings"] or rb["unstable"]:
            raise SystemExit("robustness check failed")
    env.close()


if __name__ == "__main__":
    main()
