"""Shared test fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The third-party RGB-D recordings in ``../shared/data`` (see its README); skip when absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data not found: third-party recordings are needed for this test")
    return SHARED_DATA


@pytest.fixture(scope="module")
def tiny_finetune(tmp_path_factory):
    """``(root, dataset, checkpoint)``: a 4-frame synthetic dataset and a random compact detector
    (96x128 input, trainable BatchNorm) saved as the starting checkpoint of a fine-tuning test."""
    import torch

    from lookaround_cli.detection.checkpoint import model_payload, save_checkpoint
    from lookaround_cli.detection.config import compact_config
    from lookaround_cli.detection.models import build_detector
    from lookaround_cli.detection.synthetic import make_synthetic_dataset

    root = tmp_path_factory.mktemp("ft")
    ds = make_synthetic_dataset(root / "ds", frames=4)
    cfg = compact_config(min_size=96, max_size=128, frozen_bn=False)
    torch.manual_seed(0)
    ckpt = save_checkpoint(root / "init.pt", model_payload(build_detector(cfg), cfg))
    return root, ds, ckpt
