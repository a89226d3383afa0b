"""Checkpoint selection by held-out plan error (lerobot_seq2seq.selection, seq2seq-select)."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
import torch

from dataset_tools.reader import read_episodes
from lerobot_seq2seq.harness.checkpoints import load_checkpoint
from lerobot_seq2seq.model_card import load_card
from lerobot_seq2seq.scripts import select as select_cli
from lerobot_seq2seq.selection import (
    final_target_deltas,
    final_target_errors,
    held_out_episodes,
    score,
    select_checkpoint,
    selected_checkpoint,
)
from tests.policy.conftest import batch_of, build, fit, small_config, training_dataset

TRAIN = list(range(16))  # the synthetic dataset has 24 episodes: 8 held out


def _fit(policy, pre, cfg, root, steps):
    """A few hundred full-batch steps on the training episodes (the hidden-offset task of test_seq2seq)."""
    ds = training_dataset(cfg, root)
    lengths = [int(n) for n in ds.meta.episodes["length"]]
    starts = np.cumsum([0, *lengths])[:-1]
    fit(policy, pre(batch_of(ds, [int(starts[e]) for e in TRAIN])), steps)


def _save(policy, pre, post, run, step, root):
    out = run / "checkpoints" / f"{step:06d}" / "pretrained_model"
    policy.save_pretrained(out)
    pre.save_pretrained(out)
    post.save_pretrained(out)
    train_cfg = {"dataset": {"repo_id": "local/synthetic", "root": str(root), "episodes": TRAIN}}
    (out / "train_config.json").write_text(json.dumps(train_cfg))


@pytest.fixture(scope="module")
def selection_run(tmp_path_factory, synthetic_root):
    """A run folder whose EARLIER checkpoint (step 200) is trained and whose LAST (step 400) is untrained:
    selection must pick the one that plans better on the held-out episodes, not the last."""
    torch.manual_seed(0)
    # the paper's tokens: on 16 synthetic episodes the geometry features' per-step statistics overfit, and
    # this test is about what selection picks, not about the features
    cfg = small_config(
        n_components=2, wrench_reference="absolute", augment_wrench_noise=[0.0, 0.0], encoder_features=[]
    )
    run = tmp_path_factory.mktemp("run")
    untrained, pre, post = build(cfg, synthetic_root)
    _save(untrained, pre, post, run, 400, synthetic_root)
    trained, pre, post = build(cfg, synthetic_root)
    _fit(trained, pre, cfg, synthetic_root, 200)
    _save(trained, pre, post, run, 200, synthetic_root)
    return run


@pytest.mark.slow
def test_the_held_out_episodes_are_those_the_run_did_not_train_on(selection_run, synthetic_root):
    root, held = held_out_episodes(selection_run)
    assert root == synthetic_root
    assert held == list(range(16, 24))


def test_selection_picks_the_lower_held_out_plan_error_not_the_last_step(selection_run, synthetic_root):
    sel = select_checkpoint(selection_run)
    scores = {c.step: c.score for c in sel.candidates}
    assert set(scores) == {200, 400}
    assert scores[200] < scores[400]  # the trained one plans better on demonstrations it never saw
    assert sel.selected_step == 200
    best = selection_run / "checkpoints" / "000200" / "pretrained_model"
    assert selected_checkpoint(selection_run).resolve() == best.resolve()
    saved = json.loads((selection_run / "selection.json").read_text())
    assert saved["selected_step"] == 200 and saved["held_out_episodes"] == list(range(16, 24))
    # The score is what the module says it is, on the same episodes.
    loaded = load_checkpoint(selected_checkpoint(selection_run))
    held = read_episodes(synthetic_root, list(range(16, 24)))
    err = final_target_errors(loaded, held)
    assert scores[200] == pytest.approx(score(err))
    # Planar errors (the default): the x-y distance and |d yaw| of the deltas; else the full norms.
    d = final_target_deltas(loaded, held)
    np.testing.assert_allclose(err, np.c_[np.hypot(d[:, 0], d[:, 1]), np.abs(d[:, 5])], rtol=1e-6)
    full = final_target_errors(loaded, held, planar=False)
    norms = np.c_[np.linalg.norm(d[:, :3], axis=1), np.linalg.norm(d[:, 3:], axis=1)]
    np.testing.assert_allclose(full, norms)
    # The selected checkpoint's card says it was selected, and by what.
    card = load_card(selected_checkpoint(selection_run))
    assert card is not None
    assert "## Checkpoint selection" in card.text and "step 200" in card.text
    assert card.data.to_dict()["seq2seq"]["selection"]["selected_step"] == 200


def test_the_score_is_the_mean_of_the_worse_of_position_and_rotation_in_tolerances():
    err = np.array([[0.003, 0.0], [0.0, np.radians(2.0)], [0.0015, np.radians(0.5)]])
    assert score(err, (0.003, np.radians(1.0))) == pytest.approx((1.0 + 2.0 + 0.5) / 3)


def test_a_run_that_held_nothing_out_is_refused_with_the_fix(tmp_path, selection_run):
    cfg_path = selection_run / "checkpoints" / "000400" / "pretrained_model" / "train_config.json"
    other = tmp_path / "run"
    (other / "checkpoints").mkdir(parents=True)
    shutil.copytree(cfg_path.parent, other / "checkpoints" / "000400" / "pretrained_model")
    cfg = json.loads(cfg_path.read_text())
    cfg["dataset"]["episodes"] = None
    (other / "checkpoints" / "000400" / "pretrained_model" / "train_config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match=re.escape("nothing is held out to select on")):
        held_out_episodes(other)
    assert select_cli.main([str(other)]) == 1  # the CLI reports it without a traceback


def test_the_cli_checks_its_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit):
        select_cli.main([str(tmp_path), "--tolerance", "3"])
    assert "expected two numbers 'mm,deg'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        select_cli.main([str(tmp_path / "missing")])
    assert "is not a folder" in capsys.readouterr().err
