"""The exploration bank with several training processes (accelerate / torch.distributed): the checkpoint,
written by process 0 alone, carries the training episodes of every process. As in lerobot-train (LeRobot 0.7),
every process calls save_pretrained; the others write nothing (here: into a folder of their own)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_seq2seq.modeling_seq2seq import Seq2SeqPolicy
from tests.policy.conftest import batch_of, build, small_config

EPISODES_OF_RANK = ([1, 9], [4, 17])  # each process trains on other episodes (its shard)
LENGTH = 16  # frames per synthetic episode


def _train_one_step(rank: int, world: int, init_file: str, root: str, out: str) -> None:
    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=world)
    try:
        policy, pre, _ = build(small_config(), Path(root))
        ds = LeRobotDataset("local/synthetic", root=root)
        frames = [LENGTH * ep + t for ep in EPISODES_OF_RANK[rank] for t in (0, 7)]
        policy.train()
        policy.forward(pre(batch_of(ds, frames)))
        policy.save_pretrained(out if rank == 0 else f"{out}_rank{rank}")
        dist.barrier()
    finally:
        dist.destroy_process_group()


@pytest.mark.slow
def test_every_process_episodes_reach_the_saved_bank(tmp_path, distinct_root):
    out = tmp_path / "ckpt"
    mp.spawn(
        _train_one_step,
        args=(2, str(tmp_path / "init"), str(distinct_root), str(out)),
        nprocs=2,
        join=True,
    )
    assert not any(Path(f"{out}_rank1").iterdir()), "a process other than the main one wrote files"
    full, _, _ = build(small_config(), distinct_root)
    loaded = Seq2SeqPolicy.from_pretrained(out)
    expected = sorted(EPISODES_OF_RANK[0] + EPISODES_OF_RANK[1])
    assert loaded.config.exploration_bank_size == len(expected)
    assert torch.equal(loaded.bank_actions, full.bank_actions[expected])
