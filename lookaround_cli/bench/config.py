"""Settings of the Table I experiment (`lookaround bench table1`): which scenes are explored and which
are tested, the rows (exploration policies) and columns (perception methods), the frame budget and the
fine-tuning recipe every cell shares.

Paths in a config file are relative to the current directory (the repository root for the bundled
configs), except ``base:``, which names the file a config starts from relative to the config itself. Defaults are the full table at the scale this 2-core machine runs in a few hours; ``QUICK``
is the `--quick` preset that ``make demo`` runs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lookaround_cli.bundled import find_bundled
from lookaround_cli.config_file import load_config_file
from lookaround_cli.config_override import override
from lookaround_cli.errors import InputError
from lookaround_cli.labeling.methods.registry import get_method

#: Perception methods (columns), in the paper's order.
COLUMNS = ("self-training", "seal", "reconciliation", "ground-truth")
#: Which losses each column fine-tunes with: (soft targets, triplet); a method column's are its
#: method's (:class:`lookaround_cli.labeling.methods.FinetuneLosses`), ground truth has neither.
COLUMN_LOSSES = {**{c: (get_method(c).losses.soft_targets, get_method(c).losses.triplet) for c in COLUMNS
                    if c != "ground-truth"}, "ground-truth": (False, False)}
#: The row name that stands for "the best baseline row" in ``key_rows``.
BEST_BASELINE = "best-baseline"


def resolve_path(path: str) -> str:
    """``path`` as given when it exists (or is not a path), else the bundled file of that relative path
    (:func:`lookaround_cli.bundled.find_bundled`: the checkout's or the installed ``data_samples/``,
    ``policies/``), so the bundled presets run from anywhere."""
    p = Path(path)
    if p.is_absolute() or p.exists():
        return path
    alt = find_bundled(p)
    return str(alt) if alt is not None else path  # generator specs (shifted:300) never exist as files


#: Non-learned policies: a row of one of them counts as a baseline (``best-baseline``) when a row is
#: given by its policy name alone. ``untrained`` is a control of the learned row, not a baseline.
BASELINE_POLICIES: tuple[str, ...] = ("random-goals", "frontier", "greedy-disagreement")

@dataclass(frozen=True)
class RowSpec:
    """One exploration policy (a row).

    Attributes:
        name: row label in the table.
        policy: ``random-goals``, ``frontier``, ``greedy-disagreement``, ``untrained[:SEED]`` (the
            network with random weights), ``lookaround`` (the bundled policy) or a policy file/folder.
        stochastic: sample a learned policy's goals (else its mean goal).
        baseline: counts as a baseline for ``best-baseline`` (the non-learned rows).
    """

    name: str
    policy: str
    stochastic: bool = False
    baseline: bool = False


def _default_rows() -> list[RowSpec]:
    return [RowSpec("random goals", "random-goals", baseline=True), RowSpec("frontier", "frontier", baseline=True),
            RowSpec("Look Around", "lookaround", stochastic=True)]


def _default_finetune() -> dict[str, Any]:
    # Not the paper's SGD 1e-4 x 10 epochs over 7,500 frames per policy: with a few hundred frames per
    # row that recipe hardly moves the weights. AdamW (as in the compact detector's pretraining) at a
    # fifth of the pretraining rate, constant, a fixed number of epochs; the same for every cell.
    # Frames without a label are left out: with pseudo-labels they are mostly missed objects, and
    # as negatives they cost every label-free cell 1-5 points (README, Table I). Background proposals
    # are distilled towards the off-the-shelf detector, so that the classes the labels lack are not unlearnt.
    return {"optimizer": "adamw", "lr": 1e-4, "weight_decay": 1e-4, "epochs": 3, "batch_size": 8, "micro_batch": 4,
            "workers": 0, "threads": 1, "select": "last", "skip_unlabelled": True, "distill_weight": 1.0}


def _default_label() -> dict[str, Any]:
    # Both chosen on validation scenes (shifted:302, shifted:303), not on the explore or test scenes
    # (README, Table I). Merging co-detected instances reconciles objects that the detector calls
    # one class from some sides and another from others (a couch seen as a tv), which same-class
    # components split into overlapping labels of both classes; a view support of 0.2 keeps objects
    # that are confidently detected in a fifth of the views that see them (0.3 dropped every object of
    # one validation scene).
    return {"merge_codetected": True, "min_view_support": 0.2}


@dataclass(frozen=True)
class Table1Config:
    """The whole experiment.

    Attributes:
        detector: the off-the-shelf detector checkpoint (the compact detector pretrained on source scenes).
        explore_scenes: scenes the robot explores, in a style the detector never saw (default: the
            ``shifted`` family, see :mod:`lookaround_cli.sim.styles`); specs as ``explore --scene`` takes
            (``shifted:300``, ``target:300``, a scene folder).
        test_scenes: other scenes of that style, never explored: the test set.
        test_views: random viewpoints (varied headings) per test scene, with ground truth.
        steps_per_scene: actions per exploration episode (frames = steps + 1), the same for every row.
        width, height: image size (px) of exploration and test frames.
        rows: exploration policies.
        columns: perception methods (subset of :data:`COLUMNS`).
        seeds: seeds of the key cells (the first seed runs every cell).
        key_rows / key_columns: the cells that run with every seed; ``best-baseline`` names the baseline
            row with the highest first-seed mAP@50 in the first key column.
        explore_detector: detections that build the robot's online map while exploring: ``detector``
            (the off-the-shelf detector, as on a real robot) or ``gt-noisy``.
        label_detections: detections the label-free columns label from: ``detector`` (the
            off-the-shelf detector's, cached on the explored frames) or ``gt-noisy`` (the
            simulator's true masks with view-dependent class noise, seeded by the row's seed: the
            error model the map can outvote; a diagnosis, not a label-free method).
        goal_interval: most steps spent on one goal.
        explore_map_score_threshold: detections scoring lower stay out of the robot's online map
            while exploring (``ExplorerConfig.map_score_threshold``). 0 (every detection) is what
            every Table I run so far used and what the bundled policy was trained with; the
            labeller's 0.5 is the issue-20 alignment for policies trained with it.
        finetune: :class:`~lookaround_cli.detection.engine.TrainConfig` keys shared by every cell
            (the soft/triplet switches are set per column).
        label: :class:`~lookaround_cli.labeling.config.LabelConfig` keys shared by every label method
            (default: merged co-detected instances, view support 0.2; a file's ``label`` table replaces them).
        detect_batch: images per detector forward pass.
        jobs: cells fine-tuned in parallel processes (each with ``finetune.threads`` torch threads).
        picture_scene: the explore scene whose trajectories are drawn side by side (default: the first).
    """

    detector: str = "data_samples/detector/compact_source.pt"
    explore_scenes: tuple[str, ...] = ("shifted:300", "shifted:301")
    test_scenes: tuple[str, ...] = ("shifted:100", "shifted:101")
    test_views: int = 60
    steps_per_scene: int = 150
    width: int = 320
    height: int = 240
    rows: tuple[RowSpec, ...] = field(default_factory=lambda: tuple(_default_rows()))
    columns: tuple[str, ...] = COLUMNS
    seeds: tuple[int, ...] = (0, 1)
    key_rows: tuple[str, ...] = ("Look Around", BEST_BASELINE)
    key_columns: tuple[str, ...] = ("reconciliation",)
    explore_detector: str = "detector"
    label_detections: str = "detector"
    goal_interval: int = 20
    explore_map_score_threshold: float = 0.0
    finetune: dict[str, Any] = field(default_factory=_default_finetune)
    label: dict[str, Any] = field(default_factory=_default_label)
    detect_batch: int = 2
    jobs: int = 2
    picture_scene: str | None = None

    def validate(self) -> None:
        """Raise InputError for an inconsistent config."""
        bad = [c for c in self.columns if c not in COLUMNS]
        if bad:
            raise InputError(f"table1 columns: unknown {', '.join(bad)} (known: {', '.join(COLUMNS)})")
        names = [r.name for r in self.rows]
        if len(set(names)) != len(names) or not names:
            raise InputError(f"table1 rows: names must be unique and at least one, got {names}")
        for k in self.key_rows:
            if k != BEST_BASELINE and k not in names:
                raise InputError(f"table1 key_rows: {k!r} is not a row ({', '.join(names)})")
        for k in self.key_columns:
            if k not in self.columns:
                raise InputError(f"table1 key_columns: {k!r} is not a column ({', '.join(self.columns)})")
        if not self.seeds:
            raise InputError("table1 seeds: give at least one")
        if not self.explore_scenes or not self.test_scenes:
            raise InputError("table1: explore_scenes and test_scenes must not be empty")
        overlap = set(self.explore_scenes) & set(self.test_scenes)
        if overlap:
            raise InputError(f"table1: scenes {sorted(overlap)} are both explored and tested; the test set must be unseen")
        for key in ("explore_detector", "label_detections"):
            if getattr(self, key) not in ("detector", "gt-noisy"):
                raise InputError(f"table1 {key} must be 'detector' or 'gt-noisy', got {getattr(self, key)!r}")
        if self.steps_per_scene < 1 or self.test_views < 1 or self.jobs < 1:
            raise InputError("table1: steps_per_scene, test_views and jobs must be >= 1")
        if not Path(self.detector).is_file() and self.detector.upper() != "DEFAULT":
            raise InputError(f"table1 detector: {self.detector} not found (the off-the-shelf checkpoint; relative paths "
                             "are looked up in the current directory, then in the lookaround checkout)")

    def resolved(self) -> "Table1Config":
        """A copy with the detector and scene-folder paths resolved (:func:`resolve_path`)."""
        return dataclasses.replace(self, detector=resolve_path(self.detector),
                                   explore_scenes=tuple(resolve_path(s) for s in self.explore_scenes),
                                   test_scenes=tuple(resolve_path(s) for s in self.test_scenes))

    def rows_by_name(self) -> dict[str, RowSpec]:
        return {r.name: r for r in self.rows}


#: The `--quick` preset (`make demo`): one row, two columns, the bundled target scene, a few minutes.
QUICK = Table1Config(
    explore_scenes=("data_samples/scenes/shifted-seed3",), test_scenes=("shifted:100",), test_views=40,
    steps_per_scene=120, rows=(RowSpec("Look Around", "lookaround", stochastic=True),),
    columns=("self-training", "reconciliation"), seeds=(0,), key_rows=(), key_columns=(),
    finetune={**_default_finetune(), "epochs": 2}, jobs=1)


def _rows_from(values: Any) -> tuple[RowSpec, ...]:
    if not isinstance(values, list):
        raise InputError("table1 rows: expected a list of {name, policy, stochastic, baseline} tables")
    out = []
    for v in values:
        if isinstance(v, str):
            # the untrained control samples its goals as the Look Around row does
            v = {"name": v, "policy": v, "baseline": v in BASELINE_POLICIES, "stochastic": v.split(":")[0] == "untrained"}
        if not isinstance(v, dict) or "name" not in v or "policy" not in v:
            raise InputError(f"table1 rows: each row needs a name and a policy, got {v!r}")
        out.append(override(RowSpec(str(v["name"]), str(v["policy"])), v, "table1 row"))
    return tuple(out)


#: the key that names the config file a config file starts from (a path relative to the file)
BASE_KEY = "base"
#: the key listing dotted keys to drop after the merge (``label.merge_codetected``): back to the default
UNSET_KEY = "unset"


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` applied on ``base``: nested tables merge key by key, any other value replaces."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _unset(values: dict[str, Any], keys: Any, where: Path) -> None:
    """Remove the dotted ``keys`` from ``values`` in place (a key the merge does not hold is an error)."""
    if not isinstance(keys, list) or not all(isinstance(k, str) for k in keys):
        raise InputError(f"{where}: {UNSET_KEY} must be a list of dotted keys, e.g. [label.merge_codetected]")
    for key in keys:
        *parents, last = key.replace("-", "_").split(".")
        table: Any = values
        for p in parents:
            table = table.get(p) if isinstance(table, dict) else None
        if not isinstance(table, dict) or last not in table:
            raise InputError(f"{where}: {UNSET_KEY}: {key!r} is not set by the file or its bases")
        del table[last]


def read_table1_file(path: Path | str, _seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The values of a Table I config file with its ``base:`` chain applied (``base`` and ``unset``
    removed): what the file means on its own, before defaults.

    A file may name another with ``base: OTHER.yaml`` (relative to the file); its keys apply over the
    base's, nested tables (``finetune``, ``label``, ``label.map``) merging key by key, lists and
    scalars replacing. ``unset: [dotted.key, ...]`` then drops keys, so that they take their defaults.

    Raises:
        InputError: an unreadable file, a missing base, a cycle of bases, or an ``unset`` of a key
            that is not set.
    """
    path = Path(path)
    here = path.resolve()
    if here in _seen:
        chain = " -> ".join(str(p) for p in (*_seen, here))
        raise InputError(f"{path}: {BASE_KEY}: the bases form a cycle ({chain})")
    values = load_config_file(path, "table1")
    base_name = values.pop(BASE_KEY, None)
    unset = values.pop(UNSET_KEY, None)
    if base_name is not None:
        if not isinstance(base_name, str) or not base_name:
            raise InputError(f"{path}: {BASE_KEY} must be a file name, e.g. {BASE_KEY}: table1.yaml")
        base_path = path.parent / base_name
        if not base_path.is_file():
            raise InputError(f"{path}: {BASE_KEY}: {base_path} does not exist (it is relative to {path.parent})")
        values = _merge(read_table1_file(base_path, (*_seen, here)), values)
    if unset is not None:
        _unset(values, unset, path)
    return values


def load_table1_config(path: Path | str | None, base: Table1Config = Table1Config(),
                       overrides: dict[str, Any] | None = None) -> Table1Config:
    """Read a YAML/TOML/JSON config (a ``table1`` table or the top level) over ``base``.

    Args:
        path: the file, or None for ``base`` alone; its ``base:`` chain is applied first
            (:func:`read_table1_file`).
        base: defaults (the full table, or :data:`QUICK`).
        overrides: values set after the file (CLI flags).

    Raises:
        InputError: unknown keys or inconsistent values.
    """
    values = read_table1_file(path) if path is not None else {}
    for k, v in (overrides or {}).items():
        if v is None:
            continue
        if k == "finetune" and isinstance(values.get("finetune"), dict):
            values["finetune"] = {**values["finetune"], **v}
        else:
            values[k] = v
    if "rows" in values:
        values["rows"] = _rows_from(values["rows"])
    if "finetune" in values:
        if not isinstance(values["finetune"], dict):
            raise InputError("table1 finetune: expected a table of TrainConfig keys")
        values["finetune"] = {**base.finetune, **values["finetune"]}
    for k in ("explore_scenes", "test_scenes", "columns", "key_rows", "key_columns", "seeds"):
        if k in values:
            v = values[k]
            values[k] = tuple(v) if isinstance(v, (list, tuple)) else (v,)
    cfg = override(base, values, f"{path or 'table1'}").resolved()
    cfg.validate()
    return cfg


def config_to_dict(cfg: Table1Config) -> dict[str, Any]:
    """The resolved config as JSON values (recorded in every output)."""
    d = dataclasses.asdict(cfg)
    d["rows"] = [dataclasses.asdict(r) for r in cfg.rows]
    return d
