"""The paper's Table I on our simulator: exploration policies (rows) x perception methods (columns),
each cell the mAP@50 on unseen target-style scenes of the off-the-shelf detector fine-tuned on what
that policy collected, labelled by that method.

Every cell runs the public pipeline through its library functions:
``explore run`` (ROS 2 bag) -> ``ingest`` -> ``detect`` -> ``label`` -> ``finetune`` -> ``eval``.
Output folder (resumable: every stage skips what a previous run already finished)::

    OUT/config.json                      resolved config + tool version
    OUT/scenes/                          generated scenes
    OUT/test/SCENE/                      test datasets (random viewpoints, ground truth)
    OUT/offtheshelf/                     eval report of the off-the-shelf detector
    OUT/rows/ROW/seedS/logs/SCENE/       the exploration logs (+ explore/ pictures, trace)
    OUT/rows/ROW/seedS/data/SCENE/       ingested datasets (+ detections/, labels/, maps/)
    OUT/cells/ROW/COLUMN/seedS/          finetune/ (model.pt, metrics, loss curve), eval/, result.json
    OUT/table1.json, OUT/table1.md, OUT/pictures/
"""

from __future__ import annotations

import json
import os
import re
import shutil
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import nullcontext
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from lookaround_cli import __version__
from lookaround_cli.bench.config import BEST_BASELINE, COLUMN_LOSSES, Table1Config, config_to_dict
from lookaround_cli.errors import InputError
from lookaround_cli.io.atomic import write_json_atomic

Log = Callable[[str], None]
FORMAT = "lookaround-table1"


def slug(name: str) -> str:
    """A folder name for a row, column or scene spec (a scene folder: its last component)."""
    if "/" in name:
        name = Path(name.rstrip("/")).name
    return re.sub(r"[^A-Za-z0-9.]+", "-", name.strip()).strip("-").lower() or "x"


@dataclass(frozen=True)
class Cell:
    """One fine-tuning run: a row's data, a column's labels, a seed."""

    row: str
    column: str
    seed: int


#: config keys a resumed run may extend at the end (new seeds, key rows or key columns only add cells)
EXTENDABLE = ("seeds", "key_rows", "key_columns")
#: config keys that change how a run is executed, not what it computes (a resumed run may change them)
EXECUTION = ("jobs",)


#: config keys (of the table and of the label configs) added after runs were recorded, with the value
#: that computes what the code before them did: a recorded run that lacks one resumes when the new
#: config has that value
CONFIG_KEYS_ADDED: dict[str, Any] = {"label_detections": "detector", "explore_map_score_threshold": 0.0}
LABEL_KEYS_ADDED: dict[str, Any] = {"min_label_score": None}


def _label_doc(doc: dict[str, Any]) -> dict[str, Any]:
    """The per-column label configs of a config document, with :data:`LABEL_KEYS_ADDED` filled in
    where a recorded document lacks them."""
    return {c: {**LABEL_KEYS_ADDED, **v} if isinstance(v, dict) else v for c, v in (doc.get("label") or {}).items()}


def _identity(doc: dict[str, Any]) -> dict[str, Any]:
    """A config document without its :data:`EXECUTION` keys, with :data:`CONFIG_KEYS_ADDED` filled in."""
    cfg = {**CONFIG_KEYS_ADDED, **(doc.get("config") or {})}
    return {**doc, "config": {k: v for k, v in cfg.items() if k not in EXECUTION}}


def same_run(old: dict[str, Any], new: dict[str, Any], labels: bool = True) -> bool:
    """Whether two ``config.json`` documents compute the same run (:data:`EXECUTION` keys aside);
    ``labels=False`` compares the table's config only, not the resolved label configs."""
    return _identity(old)["config"] == _identity(new)["config"] and (not labels or _label_doc(old) == _label_doc(new))


def _added(old: dict[str, Any], new: dict[str, Any]) -> dict[str, list[Any]] | None:
    """What config document ``new`` adds to ``old``, or None where it changes anything else.

    A resumed run may append seeds, key rows or key columns (the first key column, which picks the
    best baseline, stays) and may add perception columns anywhere in ``columns`` (their order is
    only the table's); the label configs of the columns ``old`` had must be unchanged. Each of these
    only adds cells, from the explored data already there. :data:`EXECUTION` keys are not compared.

    Returns:
        ``{key: added values}`` for ``EXTENDABLE`` and ``columns`` (all empty when nothing was added),
        or None.
    """
    a, b = dict(_identity(old)["config"]), dict(_identity(new)["config"])
    added: dict[str, list[Any]] = {}
    for key in EXTENDABLE:
        xa, xb = list(a.pop(key, [])), list(b.pop(key, []))
        if xb[:len(xa)] != xa:
            return None
        added[key] = xb[len(xa):]
    ca, cb = list(a.pop("columns", [])), list(b.pop("columns", []))
    if not set(ca) <= set(cb) or [c for c in cb if c in ca] != ca:
        return None
    added["columns"] = [c for c in cb if c not in ca]
    la, lb = _label_doc(old), _label_doc(new)
    if a != b or any(lb.get(c) != v for c, v in la.items()) or set(lb) - set(la) - set(added["columns"]):
        return None
    return added


class Table1Run:
    """State and stages of one Table I run in ``out``.

    Args:
        cfg: the experiment.
        out: output folder.
        log: where progress lines go.
    """

    def __init__(self, cfg: Table1Config, out: Path | str, log: Log = print, bar: Callable[..., Any] | None = None) -> None:
        self.cfg = cfg
        # absolute: the label and training code read relative label paths against the dataset folder
        self.out = Path(out).resolve()
        self.log = log
        self.bar = bar
        self.scene_cache = self.out / "scenes"
        self.timings: dict[str, float] = {}

    # ------------------------------------------------------------------ folders
    def test_dir(self, scene: str) -> Path:
        return self.out / "test" / slug(scene)

    def row_dir(self, row: str, seed: int) -> Path:
        return self.out / "rows" / slug(row) / f"seed{seed}"

    def log_dir(self, row: str, seed: int, scene: str) -> Path:
        return self.row_dir(row, seed) / "logs" / slug(scene)

    def data_dir(self, row: str, seed: int, scene: str) -> Path:
        return self.row_dir(row, seed) / "data" / slug(scene)

    def cell_dir(self, cell: Cell) -> Path:
        return self.out / "cells" / slug(cell.row) / slug(cell.column) / f"seed{cell.seed}"

    def _bar(self, description: str, unit: str) -> Any:
        """A progress context yielding ``update(done, total)`` (or None without a bar factory)."""
        return self.bar(description, unit) if self.bar is not None else nullcontext(None)

    # ------------------------------------------------------------------ stages
    def label_config(self, method: str) -> Any:
        """The resolved :class:`LabelConfig` of one perception column."""
        from lookaround_cli.config_override import override
        from lookaround_cli.labeling.config import LabelConfig

        # override() merges a nested ``map`` table into the MapConfig (a plain replace would leave a dict)
        return override(LabelConfig(method=method), dict(self.cfg.label), "table1 label")

    def config_doc(self) -> dict[str, Any]:
        """What ``config.json`` records: the run's config and the resolved label config of each
        map column (so that a changed label default is a changed config, not a silent reuse)."""
        label = {c: self.label_config(c).to_dict() for c in self.cfg.columns if c != "ground-truth"}
        return {"format": FORMAT, "version": __version__, "config": json.loads(json.dumps(config_to_dict(self.cfg))),
                "label": json.loads(json.dumps(label))}

    def prepare(self, overwrite: bool) -> None:
        """Create ``out`` (or check that it holds a run of the same config, to resume it)."""
        cfg_path = self.out / "config.json"
        doc = self.config_doc()
        if self.out.exists() and any(not p.name.startswith(".") for p in self.out.iterdir()):
            from lookaround_cli.io.output_dir import output_kind

            if output_kind(self.out) != "table1":
                raise InputError(f"{self.out}: exists and is not a table1 output folder (no table1 config.json); choose another `out`")
            old = json.loads(cfg_path.read_text())
            added = _added(old, doc)
            if added is not None and any(added.values()):
                self.log("adding " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in added.items() if v)
                         + f" to the run in {self.out}")
            elif not same_run(old, doc):
                if not overwrite:
                    raise InputError(f"{self.out}: holds a table1 run with another config; pass `overwrite=True` to "
                                     "start again, or another `out`")
                shutil.rmtree(self.out)
            else:
                self.log(f"resuming the run in {self.out}")
        self.out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(cfg_path, doc)

    def _scene(self, spec: str) -> tuple[Any, str]:
        from lookaround_cli.policy.scenes import parse_scenes

        refs = parse_scenes([spec])
        if len(refs) != 1:
            raise InputError(f"table1 scene {spec!r}: names {len(refs)} scenes; give one per entry")
        return refs[0].load(self.scene_cache), refs[0].key

    def _sim_config(self, seed: int) -> Any:
        from lookaround_cli.sim.simulator import SimConfig

        return SimConfig(width=self.cfg.width, height=self.cfg.height, noise=True, seed=seed)

    def test_sets(self) -> list[Path]:
        """Write (or reuse) the test datasets."""
        from lookaround_cli.sim.recorder import write_testset

        out = []
        for i, spec in enumerate(self.cfg.test_scenes):
            d = self.test_dir(spec)
            if not (d / "dataset.json").is_file():
                scene, _ = self._scene(spec)
                self.log(f"test set: {self.cfg.test_views} views of {spec}")
                with self._bar(f"test set {spec}", "views") as update:
                    write_testset(scene, d, self.cfg.test_views, self._sim_config(10_000 + i), min_objects=1, progress=update)
            out.append(d)
        return out

    def explore(self, row: str, seed: int) -> None:
        """Explore every explore scene with the row's policy, then ingest and detect (what is done is skipped)."""
        from lookaround_cli.io.dataset import Dataset
        from lookaround_cli.io.ingest import IngestRequest, run_ingest
        from lookaround_cli.policy.config import DetectorConfig, ExplorerConfig
        from lookaround_cli.policy.goals import make_goal_source
        from lookaround_cli.policy.runner import run_online

        spec = self.cfg.rows_by_name()[row]
        det_spec = self.cfg.detector if self.cfg.explore_detector == "detector" else "gt-noisy"
        ex = ExplorerConfig(goal_interval=self.cfg.goal_interval, episode_steps=self.cfg.steps_per_scene,
                            map_score_threshold=self.cfg.explore_map_score_threshold,
                            detector=DetectorConfig(spec=det_spec, cache=True))
        for j, scene_spec in enumerate(self.cfg.explore_scenes):
            log_dir, data_dir = self.log_dir(row, seed, scene_spec), self.data_dir(row, seed, scene_spec)
            if not (log_dir / "explore" / "summary.json").is_file():
                scene, key = self._scene(scene_spec)
                scfg = self._sim_config(1000 * seed + j)
                src = make_goal_source(spec.policy, scfg.agent.radius_m, scfg.agent.turn_deg, ex.occupancy.cell_m,
                                       deterministic=not spec.stochastic)
                t0 = time.time()
                self.log(f"explore: {row}, seed {seed}, {scene_spec} ({self.cfg.steps_per_scene} steps)")
                with self._bar(f"explore {row} {scene_spec}", "steps") as update:
                    run_online(scene, key, log_dir, src, ex, scfg, "ros2", overwrite=True,
                               episode=f"{slug(row)}-s{seed}-{slug(scene_spec)}", progress=update)
                self._time("explore", t0)
            if not (data_dir / "dataset.json").is_file():
                t0 = time.time()
                with self._bar(f"ingest {row} {scene_spec}", "msgs") as update:
                    run_ingest(IngestRequest(sources=[log_dir], out=data_dir, overwrite=True), progress=update)
                self._time("ingest", t0)
            self._detect(Dataset(data_dir))

    def _detector(self) -> Any:
        from lookaround_cli.detection.config import InferenceConfig
        from lookaround_cli.detection.inference import Detector

        if not hasattr(self, "_det"):
            threads = self.cfg.finetune.get("threads")
            self._det = Detector.from_weights(self.cfg.detector, config=InferenceConfig(
                batch_size=self.cfg.detect_batch, precision="fp32", threads=threads))
        return self._det

    def _detect(self, ds: Any) -> None:
        from lookaround_cli.detection.cache import run_detection

        t0 = time.time()
        with self._bar(f"detect {ds.root.parent.parent.parent.name} {ds.root.name}", "frames") as update:
            cache = run_detection(ds, "offtheshelf", self._detector(), progress=update)
        if cache.frames_run:
            self._time("detect", t0)

    def label(self, row: str, seed: int, columns: tuple[str, ...]) -> dict[str, dict[str, Any]]:
        """Pseudo-labels of every needed method on every dataset of the row; returns their summaries."""
        from lookaround_cli.labeling.pipeline import run_label

        out: dict[str, dict[str, Any]] = {}
        for col in columns:
            if col == "ground-truth":
                continue
            per_scene = {}
            source = "offtheshelf" if self.cfg.label_detections == "detector" else f"gt-noisy:{seed}"
            for scene_spec in self.cfg.explore_scenes:
                d = self.data_dir(row, seed, scene_spec)
                lab = d / "labels" / f"{col}.json"
                summ = lab.with_name(f"{col}.summary.json")
                if not lab.is_file() or not summ.is_file():
                    t0 = time.time()
                    run_label(d, source, lab, self.label_config(col), overwrite=True)
                    self._time("label", t0)
                per_scene[scene_spec] = json.loads(summ.read_text()) if summ.is_file() else {}
            out[col] = per_scene
        return out

    def _time(self, stage: str, t0: float) -> None:
        self.timings[stage] = round(self.timings.get(stage, 0.0) + time.time() - t0, 2)

    def cell_args(self, cell: Cell, test_sets: list[Path]) -> dict[str, Any]:
        """Everything a worker process needs to fine-tune and score one cell."""
        sources = []
        for scene_spec in self.cfg.explore_scenes:
            d = self.data_dir(cell.row, cell.seed, scene_spec)
            sources.append([str(d), None if cell.column == "ground-truth" else str(d / "labels" / f"{cell.column}.json")])
        soft, triplet = COLUMN_LOSSES[cell.column]
        ft = {**self.cfg.finetune, "use_soft": soft, "use_triplet": triplet, "seed": cell.seed}
        if not triplet:
            ft.setdefault("group_views", False)
        return {"cell": [cell.row, cell.column, cell.seed], "out": str(self.cell_dir(cell)), "sources": sources,
                "weights": self.cfg.detector, "finetune": ft, "test_sets": [str(t) for t in test_sets],
                "detect_batch": self.cfg.detect_batch}


def evaluate_on(weights: str, test_sets: Sequence[Path | str], name: str, out: Path, threads: int | None,
                batch: int = 2) -> dict[str, Any]:
    """mAP of a checkpoint on the pooled test sets; writes the eval report into ``out``.

    Returns:
        ``{"map50", "map", "per_class": {name: ap50}, "num_images", "num_gt", "report"}`` (fractions).
    """
    from lookaround_cli.detection.config import InferenceConfig
    from lookaround_cli.detection.inference import Detector
    from lookaround_cli.evaluation.checkpoint_eval import detector_results, load_ground_truth, pool_coco
    from lookaround_cli.evaluation.coco_eval import evaluate_boxes
    from lookaround_cli.evaluation.report import write_report
    from lookaround_cli.io.dataset import Dataset

    det = Detector.from_weights(weights, config=InferenceConfig(batch_size=batch, precision="fp32", threads=threads))
    parts = []
    for t in test_sets:
        ds = Dataset(t)
        gt = load_ground_truth(ds)
        res, _ = detector_results(ds, det, name, gt, overwrite=True)
        parts.append((gt, res))
    gt, res = pool_coco(parts)
    result = evaluate_boxes(gt, res)
    paths = write_report(out, result, None, title=f"table1 eval: {name}",
                         inputs={"weights": str(weights), "test sets": [str(t) for t in test_sets]})
    return {"map50": result.map50, "map": result.map, "num_images": result.num_images, "num_gt": result.num_gt,
            "per_class": {c.name: c.ap50 for c in result.per_class}, "report": str(paths["markdown"])}


def run_cell(args: dict[str, Any]) -> dict[str, Any]:
    """Fine-tune the off-the-shelf detector on one cell's labels and score it (a worker's job).

    Writes ``result.json`` last, so a finished cell is skipped on resume.
    """
    from lookaround_cli.config_override import override
    from lookaround_cli.detection.engine import TrainConfig, train
    from lookaround_cli.detection.train_data import LabelSource

    out = Path(args["out"])
    done = out / "result.json"
    if done.is_file():
        return json.loads(done.read_text())
    t0 = time.time()
    cfg = override(TrainConfig(), dict(args["finetune"]), "table1 finetune")
    srcs = [LabelSource(Path(d), None if lab is None else Path(lab)) for d, lab in args["sources"]]
    res = train(srcs, out / "finetune", cfg, init_weights=args["weights"], overwrite=True)
    t_train = time.time() - t0
    row, column, seed = args["cell"]
    # the test sets' prediction cache is named per run: reruns of a cell with other settings (the
    # benchmarks' sweeps) pass their own name, so that two of them scored at once never share one
    name = args.get("eval_name") or f"t1-{slug(row)}-{slug(column)}-s{seed}"
    ev = evaluate_on(str(res.model_path), args["test_sets"], name, out / "eval", cfg.threads, args["detect_batch"])
    result = {"row": row, "column": column, "seed": seed, **ev, "train": {"steps": res.steps, "images_per_s": res.images_per_s,
              "epochs": res.epochs_done, "data": res.data, "wall_s": round(t_train, 1)},
              "wall_s": round(time.time() - t0, 1), "model": str(res.model_path)}
    write_json_atomic(done, result)
    # the fine-tuned weights are large and reproducible: keep only the selected model
    for p in (out / "finetune").glob("*.pt"):
        if p.name != "model.pt":
            p.unlink()
    return result


def run_cells(run: Table1Run, cells: list[Cell], test_sets: list[Path], on_done: Callable[[dict], None]) -> list[dict]:
    """Fine-tune + score ``cells``, ``cfg.jobs`` at a time in worker processes."""
    args = [run.cell_args(c, test_sets) for c in cells]
    todo = [a for a in args if not (Path(a["out"]) / "result.json").is_file()]
    results = [json.loads((Path(a["out"]) / "result.json").read_text()) for a in args if a not in todo]
    for r in results:
        on_done(r)
    if not todo:
        return results
    if run.cfg.jobs == 1 or len(todo) == 1:
        for a in todo:
            run.log(f"fine-tune: {' / '.join(map(str, a['cell']))}")
            r = run_cell(a)
            on_done(r)
            results.append(r)
        return results
    env_threads = os.environ.get("OMP_NUM_THREADS")
    os.environ["OMP_NUM_THREADS"] = str(run.cfg.finetune.get("threads") or 1)
    try:
        with ProcessPoolExecutor(max_workers=min(run.cfg.jobs, len(todo)), mp_context=get_context("spawn")) as pool:
            futs = {pool.submit(run_cell, a): a for a in todo}
            run.log(f"fine-tune: {len(todo)} cells, {min(run.cfg.jobs, len(todo))} at a time")
            failed = []
            for f in as_completed(futs):
                try:
                    r = f.result()
                except Exception as e:  # the other cells still finish; a rerun retries this one
                    cell = " / ".join(map(str, futs[f]["cell"]))
                    run.log(f"  {cell}: failed: {e}")
                    failed.append((cell, e))
                    continue
                on_done(r)
                results.append(r)
            if failed:
                raise failed[0][1]
    finally:
        if env_threads is None:
            os.environ.pop("OMP_NUM_THREADS", None)
        else:
            os.environ["OMP_NUM_THREADS"] = env_threads
    return results


def run_table1(cfg: Table1Config, out: Path | str, overwrite: bool = False, log: Log = print,
               preset: str = "custom", bar: Callable[..., Any] | None = None, command: str | None = None) -> dict[str, Any]:
    """Run (or resume) the whole experiment and write ``table1.json``, ``table1.md`` and the pictures.

    Args:
        cfg: the experiment.
        out: output folder.
        overwrite: start again when ``out`` holds a run of another config.
        log: progress lines.
        preset: name of the preset (recorded).
        bar: progress-bar factory ``bar(description, unit)`` -> context yielding ``update(done, total)``.
        command: the command line (recorded).

    Returns:
        The ``table1.json`` document.
    """
    from lookaround_cli.bench.table1_report import write_outputs

    cfg.validate()
    run = Table1Run(cfg, out, log, bar)
    run.prepare(overwrite)
    t_start = time.time()
    test_sets = run.test_sets()
    off_path = run.out / "offtheshelf" / "result.json"
    if off_path.is_file():
        off = json.loads(off_path.read_text())
    else:
        log("off-the-shelf detector on the test set")
        off = evaluate_on(cfg.detector, test_sets, "t1-offtheshelf", run.out / "offtheshelf",
                          cfg.finetune.get("threads"), cfg.detect_batch)
        write_json_atomic(off_path, off)
    log(f"off-the-shelf mAP@50: {100 * off['map50']:.2f}")

    first = cfg.seeds[0]
    explore_stats: dict[str, dict[int, list[dict]]] = {}
    label_stats: dict[str, dict[int, dict]] = {}

    def collect(row: str, seed: int, columns: tuple[str, ...]) -> None:
        run.explore(row, seed)
        explore_stats.setdefault(row, {})[seed] = [
            json.loads((run.log_dir(row, seed, s) / "explore" / "summary.json").read_text()) for s in cfg.explore_scenes]
        label_stats.setdefault(row, {})[seed] = run.label(row, seed, columns)

    results: list[dict] = []

    def done(r: dict) -> None:
        log(f"  {r['row']} / {r['column']} / seed {r['seed']}: mAP@50 {100 * r['map50']:.2f}")

    for r in cfg.rows:
        collect(r.name, first, cfg.columns)
    results += run_cells(run, [Cell(r.name, c, first) for r in cfg.rows for c in cfg.columns], test_sets, done)

    key_rows = resolve_key_rows(cfg, results)
    extra = [Cell(r, c, s) for s in cfg.seeds[1:] for r in key_rows for c in cfg.key_columns]
    for s in cfg.seeds[1:]:
        for row in key_rows:
            collect(row, s, cfg.key_columns)
    if extra:
        results += run_cells(run, extra, test_sets, done)
    # wall and stage times add up over the invocations that built this folder (a resumed run counts them all)
    tpath = run.out / "timings.json"
    acc = json.loads(tpath.read_text()) if tpath.is_file() else {}
    # (a hand-written file, for a folder that reuses another run's data, may hold only a note)
    acc["wall_s"] = round(float(acc.get("wall_s", 0.0)) + time.time() - t_start, 1)
    acc["invocations"] = int(acc.get("invocations", 0)) + 1
    stages = acc.setdefault("stages", {})
    for k, v in run.timings.items():
        stages[k] = round(stages.get(k, 0.0) + v, 1)
    write_json_atomic(tpath, acc)
    run.timings = acc["stages"]
    doc = write_outputs(run, off, results, explore_stats, label_stats, key_rows, preset, acc["wall_s"], command,
                        acc.get("note"))
    return doc


def resolve_key_rows(cfg: Table1Config, results: list[dict]) -> list[str]:
    """The key rows with ``best-baseline`` replaced by the best baseline row (first seed, first key column)."""
    out: list[str] = []
    for k in cfg.key_rows:
        if k == BEST_BASELINE:
            col = cfg.key_columns[0] if cfg.key_columns else cfg.columns[0]
            base = {r.name for r in cfg.rows if r.baseline}
            cand = [x for x in results if x["row"] in base and x["column"] == col and x["seed"] == cfg.seeds[0]]
            if cand:
                k = max(cand, key=lambda x: x["map50"])["row"]
            else:
                continue
        if k not in out:
            out.append(k)
    return out
