"""Class maps: a detector's label space -> the task class list (index 0 = background in both).

A COCO detector has 90 labels (with "N/A" gaps); the task keeps a few of them. Mapping a
probability row sums the probabilities of the source labels mapped to each task class, keeps the
background entry, drops the rest and renormalises, so the row sums to 1 over background + kept
classes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lookaround_cli.classes import DEFAULT_TASK_CLASSES
from lookaround_cli.errors import InputError

#: Other spellings of the task classes in common label spaces (COCO, VOC, Gibson/Habitat).
DEFAULT_ALIASES: dict[str, tuple[str, ...]] = {
    "couch": ("sofa",),
    "potted plant": ("pottedplant", "plant"),
    "tv": ("tvmonitor", "tv monitor", "television"),
    "dining table": ("diningtable", "table"),
}


def normalise_name(name: str) -> str:
    """Case/spacing-insensitive form of a class name (``"Potted_Plant"`` -> ``"potted plant"``)."""
    return " ".join(name.replace("_", " ").replace("-", " ").lower().split())


def synonyms(name: str, aliases: dict[str, tuple[str, ...]] | None = None) -> tuple[str, ...]:
    """Normalised other spellings of a class name, both ways: ``"sofa"`` -> ``("couch",)``,
    ``"couch"`` -> ``("sofa",)``, ``"table"`` -> ``("dining table", "diningtable")``."""
    aliases = DEFAULT_ALIASES if aliases is None else aliases
    n = normalise_name(name)
    out: list[str] = []
    for key, alts in aliases.items():
        group = [normalise_name(key)] + [normalise_name(a) for a in alts]
        if n in group:
            out.extend(g for g in group if g != n and g not in out)
    return tuple(out)


@dataclass(frozen=True)
class ClassMap:
    """Map from source labels ``0..S`` to task labels ``0..K`` (-1: dropped).

    Attributes:
        source_names: detector class names, label order 1..S.
        task_names: task class names, label order 1..K.
        index: (S+1,) int64, the task label of each source label (``index[0] == 0``).
    """

    source_names: tuple[str, ...]
    task_names: tuple[str, ...]
    index: np.ndarray

    @property
    def num_task_classes(self) -> int:
        return len(self.task_names)

    @property
    def is_identity(self) -> bool:
        """True when the detector's labels already are the task classes, in order."""
        return len(self.source_names) == len(self.task_names) and bool(
            np.array_equal(self.index, np.arange(len(self.task_names) + 1)))

    @staticmethod
    def from_names(source_names: tuple[str, ...] | list[str], task_names: tuple[str, ...] | list[str] = DEFAULT_TASK_CLASSES,
                   aliases: dict[str, tuple[str, ...]] | None = None, require_match: bool = True) -> "ClassMap":
        """Match task classes to source classes by (normalised) name, then by alias.

        Args:
            source_names: the detector's class names (label 1..S).
            task_names: the task classes (label 1..K).
            aliases: extra spellings per task class (default :data:`DEFAULT_ALIASES`).
            require_match: refuse a map in which no task class matches a source class (false for
                fine-tuning to new classes: their head rows start from the new model's initialisation).

        Raises:
            InputError: when no task class matches (and ``require_match``), or one source class would
                feed two task classes.
        """
        aliases = DEFAULT_ALIASES if aliases is None else aliases
        src = [normalise_name(n) for n in source_names]
        index = np.full(len(src) + 1, -1, np.int64)
        index[0] = 0
        for k, task in enumerate(task_names, start=1):
            wanted = [normalise_name(task), *synonyms(task, aliases)]
            hits = [s + 1 for s, n in enumerate(src) if n == wanted[0]]
            if not hits:
                hits = [s + 1 for s, n in enumerate(src) if n in wanted[1:]]
            for h in hits:
                if index[h] not in (-1, k):
                    raise InputError(f"class map: detector class {source_names[h - 1]!r} matches task classes "
                                     f"{task_names[index[h] - 1]!r} and {task!r}; pass an explicit class map")
                index[h] = k
        if require_match and not np.any(index[1:] > 0):
            raise InputError(f"class map: none of the task classes ({', '.join(task_names)}) is among the detector's "
                             f"classes ({', '.join(source_names[:12])}{', ...' if len(source_names) > 12 else ''})")
        return ClassMap(tuple(source_names), tuple(task_names), index)

    def missing_task_classes(self) -> list[str]:
        """Task classes that no detector class feeds (they will never be predicted)."""
        fed = set(int(k) for k in self.index[1:] if k > 0)
        return [n for k, n in enumerate(self.task_names, start=1) if k not in fed]

    def map_labels(self, labels: np.ndarray) -> np.ndarray:
        """Source labels -> task labels (-1 where dropped)."""
        return self.index[np.asarray(labels, dtype=np.int64)]

    def map_probs(self, probs: np.ndarray) -> np.ndarray:
        """Source probability rows (N, S+1) -> task rows (N, K+1), renormalised over kept entries.

        A row whose kept mass is 0 becomes pure background.
        """
        probs = np.asarray(probs, dtype=np.float64)
        if self.is_identity:
            return probs.astype(np.float32)
        out = np.zeros((probs.shape[0], self.num_task_classes + 1), np.float64)
        keep = self.index >= 0
        np.add.at(out.T, self.index[keep], probs[:, keep].T)
        total = out.sum(axis=1, keepdims=True)
        empty = total[:, 0] <= 0
        out[empty, 0] = 1.0
        total[empty] = 1.0
        return (out / total).astype(np.float32)

    def to_dict(self) -> dict:
        return {"source_names": list(self.source_names), "task_names": list(self.task_names),
                "index": [int(i) for i in self.index]}
