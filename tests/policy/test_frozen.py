"""Frozen outputs: the current code reproduces the saved loss, gradients, plans and rollout of fixed
weights on fixed episodes (tests/fixtures/frozen.py says what; make_frozen_seq2seq.py regenerates them
when a change is meant to alter the numbers)."""

from __future__ import annotations

import pytest
import torch
from safetensors.torch import load_file

from tests.fixtures.frozen import HERE, VARIANTS, compute, write_inputs_dataset


@pytest.fixture(scope="module")
def frozen_root(tmp_path_factory: pytest.TempPathFactory):
    inputs = load_file(HERE / "inputs.safetensors")
    return write_inputs_dataset(inputs, tmp_path_factory.mktemp("frozen") / "frozen"), inputs


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.slow
def test_current_code_reproduces_the_frozen_outputs(variant, frozen_root):
    root, inputs = frozen_root
    want = load_file(HERE / variant / "outputs.safetensors")
    got = compute(HERE / variant, root, inputs)
    assert got.keys() == want.keys()
    for key in want:
        torch.testing.assert_close(got[key], want[key], atol=1e-5, rtol=1e-5, msg=f"{variant}: {key}")
