"""Class maps: COCO label space -> task classes, with renormalised probabilities."""

from __future__ import annotations

import numpy as np
import pytest

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.detection.class_map import ClassMap
from lookaround_cli.errors import InputError


def _coco_names() -> tuple[str, ...]:
    from torchvision.models.detection import MaskRCNN_ResNet50_FPN_Weights

    return tuple(MaskRCNN_ResNet50_FPN_Weights.COCO_V1.meta["categories"][1:])


def test_coco_to_paper_classes():
    names = _coco_names()
    cm = ClassMap.from_names(names, DEFAULT_TASK_CLASSES)
    assert not cm.missing_task_classes()
    for k, task in enumerate(DEFAULT_TASK_CLASSES, start=1):
        assert cm.index[names.index(task) + 1] == k
    assert cm.map_labels(np.array([names.index("person") + 1]))[0] == -1
    probs = np.zeros((1, len(names) + 1))
    probs[0, 0] = 0.2
    probs[0, names.index("couch") + 1] = 0.3
    probs[0, names.index("tv") + 1] = 0.1
    probs[0, names.index("person") + 1] = 0.4  # dropped: the rest is renormalised
    out = cm.map_probs(probs)[0]
    np.testing.assert_allclose(out, np.array([0.2, 0.3, 0, 0, 0, 0.1, 0]) / 0.6, atol=1e-6)
    assert abs(out.sum() - 1) < 1e-6


def test_aliases_identity_and_errors():
    cm = ClassMap.from_names(("Sofa", "pottedplant", "tvmonitor"), ("couch", "potted plant", "tv"))
    assert list(cm.index) == [0, 1, 2, 3] and cm.is_identity  # same order, other spellings
    ident = ClassMap.from_names(DEFAULT_TASK_CLASSES, DEFAULT_TASK_CLASSES)
    assert ident.is_identity
    p = np.array([[0.5, 0.1, 0.1, 0.1, 0.1, 0.05, 0.05]])
    np.testing.assert_allclose(ident.map_probs(p), p.astype(np.float32))
    with pytest.raises(InputError, match="none of the task classes"):
        ClassMap.from_names(("cat", "dog"), DEFAULT_TASK_CLASSES)
    # a row with no kept mass becomes background
    cm2 = ClassMap.from_names(("cat", "couch"), ("couch",))
    np.testing.assert_allclose(cm2.map_probs(np.array([[0.0, 1.0, 0.0]])), [[1.0, 0.0]])
    assert ClassMap.from_names(("cat", "couch"), ("couch", "bed")).missing_task_classes() == ["bed"]
