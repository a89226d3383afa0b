"""The experiments' variant registry (lerobot_seq2seq/variants.py): every variant's flags, on top of its
training config, build a valid policy config the way lerobot-train parses them (draccus), each variant has
its own run folder, and `pinned` gives each release's defaults."""

from __future__ import annotations

import json
from pathlib import Path

import draccus
import pytest
from lerobot.configs.policies import PreTrainedConfig

import lerobot_policy_seq2seq  # noqa: F401  (registers the policy types)
from lerobot_seq2seq.configuration_seq2seq import RELEASE_DEFAULTS, Seq2SeqConfig
from lerobot_seq2seq.train_configs import TRAIN_CONFIGS
from lerobot_seq2seq.variants import TABLE_VARIANTS, VARIANTS, Variant, pinned

POLICY_FLAG = "--policy."


def policy_config(variant: Variant, tmp_path: Path) -> PreTrainedConfig:
    """The policy config lerobot-train would build from the variant's training config and its flags."""
    section = dict(next(c for c in TRAIN_CONFIGS if c.variant == variant.config).policy)
    cls = PreTrainedConfig.get_choice_class(section.pop("type"))
    path = tmp_path / f"{variant.folder}.json"
    path.write_text(json.dumps(section))
    assert all(flag.startswith(POLICY_FLAG) for flag in variant.overrides), variant.overrides
    args = [f"--{flag[len(POLICY_FLAG) :]}" for flag in variant.overrides]
    return draccus.parse(config_class=cls, config_path=str(path), args=args)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_every_variant_builds_a_valid_policy_config(name: str, tmp_path: Path) -> None:
    variant = VARIANTS[name]
    cfg = policy_config(variant, tmp_path)  # __post_init__ validates every field
    for flag in variant.overrides:
        field, _, raw = flag[len(POLICY_FLAG) :].partition("=")
        got = getattr(cfg, field)
        try:
            want = json.loads(raw)  # numbers, booleans, lists
        except json.JSONDecodeError:
            want = raw  # a plain string
        if isinstance(got, float):
            want = float(want)
        assert got == want, f"{name}: --policy.{field}={raw} gave {got!r}"


def test_run_folders_are_distinct_and_the_table_rows_exist() -> None:
    folders = [v.folder for v in VARIANTS.values()]
    assert len(folders) == len(set(folders)), sorted(f for f in folders if folders.count(f) > 1)
    assert set(TABLE_VARIANTS) <= set(VARIANTS)


def test_pinned_gives_each_release_its_defaults(tmp_path: Path) -> None:
    for release, values in RELEASE_DEFAULTS.items():
        cfg = policy_config(Variant(f"pin {release}", "seq2seq", pinned(release), f"pin_{release}"), tmp_path)
        assert isinstance(cfg, Seq2SeqConfig)
        assert {k: getattr(cfg, k) for k in values} == values, release
    current = Seq2SeqConfig()
    latest = max(RELEASE_DEFAULTS, key=lambda r: tuple(int(x) for x in r.split(".")))
    assert {k: getattr(current, k) for k in RELEASE_DEFAULTS[latest]} == RELEASE_DEFAULTS[latest]


def test_an_unknown_training_config_is_refused() -> None:
    with pytest.raises(ValueError, match="expected one of"):
        Variant("Mine", "seq2seq_mine")
