"""Task class space (DESIGN.md "Conventions"): index 0 is background, then the task classes."""

from __future__ import annotations

#: The paper's six task classes (COCO category names), in label order 1..6.
DEFAULT_TASK_CLASSES: tuple[str, ...] = ("couch", "potted plant", "bed", "toilet", "tv", "dining table")

BACKGROUND = "__background__"


def coco_categories(classes: tuple[str, ...] | list[str] = DEFAULT_TASK_CLASSES) -> list[dict]:
    """COCO ``categories`` entries: ids 1..K in class order."""
    return [{"id": i + 1, "name": n, "supercategory": "object"} for i, n in enumerate(classes)]
