"""Labelling methods as objects: the registry, a toy method run end to end, and who reads the methods."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from lookaround_cli.errors import InputError
from lookaround_cli.labeling import LabelConfig, run_label
from lookaround_cli.labeling.methods import DetectionLabelMethod, DetectionMethod, FinetuneLosses, MapLabelMethod, MapMethod, get_method, method_names
from lookaround_cli.labeling.methods import register, unregister

from lookaround_cli.labeling.synthetic import write_box_dataset

NOART = LabelConfig(artefacts=False)


class AllBackground(DetectionMethod):
    """The toy of docs/label.md "Adding a labelling method": no labels at all (a control)."""

    name = "all-background"
    help = "no labels: every frame is background (a control)"

    def annotate_detections(self, dets, threshold, image_id, first_ann_id, first_instance_id):
        return []


class SealTriplet(MapMethod):
    """SEAL's hard labels, fine-tuned with the triplet loss too (an ablation)."""

    name = "seal-triplet"
    help = "SEAL's labels with the triplet loss"
    losses = FinetuneLosses(soft_targets=False, triplet=True)


@pytest.fixture(scope="module")
def box_ds(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("methods") / "ds"
    write_box_dataset(root, episodes=1, frames=8, width=160, height=120, seed=0)
    return root


@pytest.fixture()
def toys():
    added = [register(AllBackground()), register(SealTriplet())]
    yield added
    for m in added:
        unregister(m.name)


def test_bundled_methods_and_their_traits() -> None:
    assert method_names() == ("reconciliation", "seal", "self-training")
    rec, seal, st = (get_method(n) for n in method_names())
    assert (rec.uses_map, rec.soft_targets, rec.losses) == (True, True, FinetuneLosses(True, True))
    assert (seal.uses_map, seal.soft_targets, seal.losses) == (True, False, FinetuneLosses(False, False))
    assert (st.uses_map, st.soft_targets, st.losses) == (False, False, FinetuneLosses(False, False))
    cfg = LabelConfig(map_score_threshold=0.4, self_training_threshold=0.7)
    assert (rec.score_threshold(cfg), seal.score_threshold(cfg), st.score_threshold(cfg)) == (0.4, 0.4, 0.7)
    assert LabelConfig(method="self-training").uses_map is False and LabelConfig().soft_targets is True
    with pytest.raises(InputError, match="method must be one of reconciliation, seal, self-training, got 'nope'"):
        LabelConfig(method="nope")


def test_registry_refuses_a_taken_name_and_keeps_the_bundled(toys) -> None:
    with pytest.raises(ValueError, match="already registered"):
        register(SealTriplet())
    with pytest.raises(ValueError, match="bundled"):
        unregister("seal")
    assert method_names()[-2:] == ("all-background", "seal-triplet")


def test_registry_refuses_a_method_without_its_kinds_hook() -> None:
    class MapWithoutProjection(DetectionMethod):  # says it builds the map but can only annotate detections
        name = "map-without-projection"
        help = "broken"
        uses_map = True

    class DetectionsWithoutHook(MapMethod):  # says it needs no map but can only annotate projections
        name = "detections-without-hook"
        help = "broken"
        uses_map = False

    with pytest.raises(ValueError, match="'map-without-projection' \\(uses_map=True\\) has no annotate_projection"):
        register(MapWithoutProjection())
    with pytest.raises(ValueError, match="'detections-without-hook' \\(uses_map=False\\) has no annotate_detections"):
        register(DetectionsWithoutHook())
    assert "map-without-projection" not in method_names() and "detections-without-hook" not in method_names()
    rec, seal, st = (get_method(n) for n in ("reconciliation", "seal", "self-training"))
    assert isinstance(rec, MapLabelMethod) and isinstance(seal, MapLabelMethod) and isinstance(st, DetectionLabelMethod)
    assert not isinstance(st, MapLabelMethod) and not isinstance(rec, DetectionLabelMethod)


def test_a_registered_detection_method_runs_end_to_end(box_ds: Path, tmp_path: Path, toys) -> None:
    res = run_label(box_ds, "gt-noisy:1", tmp_path / "bg.json", dataclasses.replace(NOART, method="all-background"))
    ref = run_label(box_ds, "gt-noisy:1", tmp_path / "st.json", dataclasses.replace(NOART, method="self-training"))
    assert res.summary.method == "all-background" and res.coco["info"]["method"] == "all-background"
    assert res.summary.labels == 0 and res.summary.frames_labelled == 0 and res.summary.instances is None
    assert all(g.vmap is None for g in res.groups)
    # the same detections as self-training saw (same threshold), none of them a label
    assert res.summary.frames_with_detections == ref.summary.frames_with_detections > 0
    assert res.summary.frames_lost == ref.summary.frames_with_detections
    assert ref.summary.labels > 0
    assert all(a["iscrowd"] == 1 for a in res.coco["annotations"])


def test_a_registered_map_method_runs_end_to_end(box_ds: Path, tmp_path: Path, toys) -> None:
    res = run_label(box_ds, "gt-noisy:1", tmp_path / "t.json", dataclasses.replace(NOART, method="seal-triplet"))
    seal = run_label(box_ds, "gt-noisy:1", tmp_path / "s.json", dataclasses.replace(NOART, method="seal"))
    assert res.summary.labels > 0 and res.summary.instances == seal.summary.instances > 0
    assert res.coco["annotations"] == seal.coco["annotations"]
    assert res.coco["info"]["soft_targets"] is False and res.coco["info"]["method"] == "seal-triplet"


def test_bench_columns_take_their_losses_from_the_methods() -> None:
    from lookaround_cli.bench.config import COLUMN_LOSSES, COLUMNS

    assert set(COLUMN_LOSSES) == set(COLUMNS)
    for c in COLUMNS:
        want = (False, False) if c == "ground-truth" else (get_method(c).losses.soft_targets, get_method(c).losses.triplet)
        assert COLUMN_LOSSES[c] == want
    assert COLUMN_LOSSES["reconciliation"] == (True, True) and COLUMN_LOSSES["seal"] == (False, False)


def test_cli_help_lists_the_registry_without_loading_the_pipeline() -> None:
    code = ("import sys; from lookaround_cli.cli.label_cmd import label; "
            "import lookaround_cli.labeling.methods.registry as r; "
            "print(' | '.join(r.method_names())); print('lookaround_cli.labeling.pipeline' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0] == "reconciliation | seal | self-training" and out[1] == "False"
    import inspect

    from lookaround_cli.cli.label_cmd import label

    option = inspect.signature(label).parameters["method"].default
    assert option.help == "reconciliation | seal | self-training." and option.default == "reconciliation"
