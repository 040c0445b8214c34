"""Ingest of robot logs (ROS 1/2 bags, MCAP) into the canonical dataset, in one streaming pass.

The pass reads the chosen colour, depth, camera-info, TF and pose topics in log-time order:

1. colour and depth are paired by header stamp (:class:`~lookaround_cli.io.pairing.StampPairer`);
2. each pair waits (bounded) until the TF / pose data around its stamp has arrived, then gets
   ``T_world_cam`` by interpolation — never extrapolation — or is dropped with a reason;
3. frames are decoded, undistorted if needed, encoded in a thread pool and written in order.

Each step is a method of ``_LogIngest`` (the state of one pass): a handler per message type,
``_resolve`` (step 2), ``_flush`` (step 3) and ``_finish`` (drop counts, warnings, the error
that explains an empty result).

Memory is bounded by the pairing and pose-wait windows, whatever the log size.
"""

from __future__ import annotations

from collections import Counter, deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable

import cv2
import numpy as np

from lookaround_cli.errors import InputError
from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.geometry.distortion import Undistorter
from lookaround_cli.geometry.tf_tree import TfLookupError, TfTree
from lookaround_cli.io.dataset import DatasetWriter, encode_depth_png, encode_depth_png_mm
from lookaround_cli.io.image_codecs import decode_color, decode_depth, decode_depth_mm
from lookaround_cli.io.ingest_stats import IngestStats
from lookaround_cli.io.messages import CameraInfoMsg, ImageMsg, LogReader, PoseMsg, TopicInfo, TransformMsg
from lookaround_cli.io.pairing import StampPairer
from lookaround_cli.io.topic_select import TopicChoice

S = 1_000_000_000


@dataclass
class LogIngestConfig:
    """Options of a log ingest (CLI: ``lookaround ingest``).

    Attributes:
        sync_tolerance_ms: max colour/depth header-stamp difference for a pair.
        stride: keep every n-th pair.
        start_s, end_s: window in seconds from the first colour stamp (None: unbounded).
        max_frames: stop after this many written frames.
        episode: episode name (default: the log's name).
        fixed_frame: world frame for TF poses (default: the root of the camera's TF tree).
        camera_frame: override the images' header frame_id.
        pose_frame: body frame a PoseStamped/PoseInFrame topic gives the pose of (default: the top
            of the camera's static TF chain, e.g. base_link; the camera itself when there is none).
        tf_wait_s: how long (log time) a frame may wait for TF samples after its stamp.
        tf_max_gap_s: do not interpolate across dynamic-TF gaps longer than this (None: no check).
        undistort: remove lens distortion given in the camera info (else refuse distorted data).
        intrinsics: user intrinsics (used when the log has no camera info, or to override it).
        rgb_format, jpeg_quality: colour image encoding in the dataset.
        depth_png_level: zlib level of the depth PNGs (0 = uncompressed and fastest).
        workers: encoder threads.
        static_tf_topics: transform topics whose transforms are static (valid for all time), besides
            those named ``.../tf_static`` (ROS) or containing ``static`` (Foxglove).
    """

    sync_tolerance_ms: float = 5.0
    stride: int = 1
    start_s: float | None = None
    end_s: float | None = None
    max_frames: int | None = None
    episode: str | None = None
    fixed_frame: str | None = None
    camera_frame: str | None = None
    pose_frame: str | None = None
    tf_wait_s: float = 5.0
    tf_max_gap_s: float | None = None
    undistort: bool = True
    intrinsics: Intrinsics | None = None
    rgb_format: str = "jpg"
    jpeg_quality: int = 95
    depth_png_level: int = 1
    workers: int = 2
    static_tf_topics: tuple[str, ...] = ()


@dataclass
class LogIngestStats(IngestStats):
    """:class:`IngestStats` plus what only a log ingest knows."""

    colour_messages: int = 0
    depth_messages: int = 0
    world_frame: str = ""
    camera_frame: str = ""
    undistorted: bool = False
    warnings: list[str] = field(default_factory=list)


def intrinsics_from_info(info: CameraInfoMsg, where: str) -> Intrinsics:
    """Intrinsics from a camera-info message; NaN/zero values raise InputError naming the topic."""
    K = np.asarray(info.K, dtype=np.float64)
    if K.size != 9:
        raise InputError(f"{where}: camera info K has {K.size} values, expected 9")
    intr = Intrinsics.from_K(K, info.width, info.height)
    try:
        return intr.validate(where)
    except ValueError as e:
        raise InputError(f"{e}; pass ingest.intrinsics to give them yourself") from None


class _PoseResolver:
    """Gives ``T_world_cam`` at a stamp from TF, or from a pose topic + static TF."""

    def __init__(self, choice: TopicChoice, cfg: LogIngestConfig, tf: TfTree) -> None:
        self.tf = tf
        self.cfg = cfg
        self.use_topic = choice.pose_source != "tf"
        self.pose_tree = TfTree(max_gap_ns=tf.max_gap_ns)
        self.pose_world: str | None = None
        self.pose_child: str | None = None  # None: PoseStamped-like, body decided at lookup

    def add_pose(self, msg: PoseMsg) -> None:
        self.pose_world = self.pose_world or msg.frame_id.lstrip("/") or "world"
        self.pose_child = msg.child_frame_id.lstrip("/") if msg.child_frame_id else None
        self.pose_tree.add(self.pose_world, "__pose_body__", msg.T, msg.stamp_ns, static=False)

    def world_frame(self, camera: str) -> str:
        if self.use_topic:
            return self.pose_world or "world"
        if self.cfg.fixed_frame:
            return self.cfg.fixed_frame.lstrip("/")
        chain = self.tf.chain_to_root(camera)
        return chain[-1]

    def _body(self, camera: str) -> str:
        if self.pose_child:
            return self.pose_child
        if self.cfg.pose_frame:
            return self.cfg.pose_frame.lstrip("/")
        chain = self.tf.chain_to_root(camera)
        top = camera
        for f in chain[:-1]:
            if not self.tf.is_static(f):
                break
            top = self.tf.parent(f) or top
        return top

    def lookup(self, camera: str, stamp_ns: int) -> np.ndarray:
        if not self.use_topic:
            return self.tf.lookup(self.world_frame(camera), camera, stamp_ns)
        if self.pose_world is None:
            raise TfLookupError("no pose message yet", retry=True)
        T_world_body = self.pose_tree.lookup(self.pose_world, "__pose_body__", stamp_ns)
        body = self._body(camera)
        if body == camera:
            return T_world_body
        return T_world_body @ self.tf.lookup(body, camera, stamp_ns)


@dataclass
class _Pending:
    colour: ImageMsg
    depth: ImageMsg


def _encode(c: ImageMsg, d: ImageMsg, und: Undistorter | None, intr: Intrinsics, cfg: LogIngestConfig
            ) -> tuple[bytes, str, bytes, np.ndarray]:
    """Decode, undistort and encode one pair in a worker thread.

    Returns:
        (colour bytes, extension, depth PNG, depth): the depth as (H, W) float32 metres, or as the
        message's uint16 millimetres when they were written as they are (``16UC1``, no undistortion).
    """
    rgb = decode_color(c)
    mm = decode_depth_mm(d)  # 16UC1: the PNG is written from the message's millimetres (same bytes)
    if und is not None and und.needed:
        mm = None
    depth = decode_depth(d) if mm is None else mm
    if rgb.shape[:2] != (intr.height, intr.width):
        raise InputError(f"{c.topic}: image is {rgb.shape[1]}x{rgb.shape[0]} but its camera info says {intr.width}x{intr.height}")
    if depth.shape != rgb.shape[:2]:
        raise InputError(
            f"{d.topic}: depth is {depth.shape[1]}x{depth.shape[0]} but colour {c.topic} is {rgb.shape[1]}x{rgb.shape[0]}: "
            "depth is not registered to colour; record aligned depth (e.g. realsense align_depth:=true, "
            ".../aligned_depth_to_color/image_raw; Azure Kinect depth_to_rgb) or choose it with topics.depth")
    if und is not None and und.needed:
        rgb, depth = und.color(rgb), und.depth(depth)
    ext = cfg.rgb_format
    params = [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality] if ext == "jpg" else [cv2.IMWRITE_PNG_COMPRESSION, 1]
    ok, buf = cv2.imencode(f".{ext}", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), params)
    if not ok:
        raise RuntimeError("colour encoding failed")
    png = encode_depth_png(depth, cfg.depth_png_level) if mm is None else encode_depth_png_mm(mm, cfg.depth_png_level)
    return buf.tobytes(), ext, png, depth


def ingest_log(reader: LogReader, topics: list[TopicInfo], choice: TopicChoice, writer: DatasetWriter,
               cfg: LogIngestConfig, episode: str, progress: Callable[[int, int], None] | None = None,
               ) -> LogIngestStats:
    """Stream a log into ``writer``.

    Args:
        reader: an open log reader.
        topics: its topics (from ``reader.topics()``).
        choice: the topics to use.
        writer: an open dataset writer (finalised by the caller).
        cfg: options.
        episode: episode name for the frames.
        progress: called as ``progress(messages_read, messages_total)``.

    Returns:
        Statistics of the ingest.

    Raises:
        InputError: depth without intrinsics, unregistered depth, TF that never connects, stamps
            from different clocks, or no frame left.
    """
    return _LogIngest(topics, choice, writer, cfg, episode).run(reader, progress)


class _LogIngest:
    """The state of one streaming pass and its stages.

    Messages are dispatched by type (:meth:`_on_transform`, :meth:`_on_pose`,
    :meth:`_on_camera_info`, :meth:`_on_image`); colour/depth pairs wait in ``waiting`` until
    :meth:`_resolve` can give them a pose, then are encoded in the pool (``inflight``) and written
    in order by :meth:`_flush`; :meth:`_finish` explains an empty result and collects warnings.
    """

    camera = "cam0"

    def __init__(self, topics: list[TopicInfo], choice: TopicChoice, writer: DatasetWriter, cfg: LogIngestConfig,
                 episode: str) -> None:
        self.choice, self.writer, self.cfg, self.episode = choice, writer, cfg, episode
        self.stats = LogIngestStats()
        self.tf = TfTree(max_gap_ns=None if cfg.tf_max_gap_s is None else int(cfg.tf_max_gap_s * S))
        self.poses = _PoseResolver(choice, cfg, self.tf)
        self.pairer = StampPairer(int(cfg.sync_tolerance_ms * 1e6))
        self.depth_info_topic = _depth_info_topic(topics, choice)
        self.read_topics = self._topics_to_read()
        by_name = {t.name: t for t in topics}
        self.total = sum(by_name[t].count for t in self.read_topics if t in by_name)

        self.intr: Intrinsics | None = cfg.intrinsics
        if self.intr is None and not choice.info:
            raise InputError(f"depth topic {choice.depth} has no camera info in this log; pass ingest.intrinsics")
        if cfg.intrinsics is not None:
            writer.add_camera(self.camera, cfg.intrinsics)
        self.und: Undistorter | None = None
        self.info_seen: CameraInfoMsg | None = None
        self.depth_K_checked = False
        self.waiting: deque[_Pending] = deque()
        self.inflight: deque[tuple[Future, ImageMsg, ImageMsg, np.ndarray]] = deque()
        self.first_colour_stamp: int | None = None
        self.n_pairs = 0
        self.last_log_ns = 0
        self.final_failures: Counter[str] = Counter()
        self.static_topics = {t.rstrip("/") for t in cfg.static_tf_topics}
        self.dynamic_edges: dict[tuple[str, str], list] = {}  # (parent, child) -> [topic, samples]
        self.pool: ThreadPoolExecutor | None = None
        self.done = False

    def _topics_to_read(self) -> list[str]:
        choice = self.choice
        read_topics = [choice.rgb, choice.depth, *choice.tf_topics]
        if choice.info:
            read_topics.append(choice.info)
        if self.depth_info_topic:
            read_topics.append(self.depth_info_topic)
        if self.poses.use_topic:
            read_topics.append(choice.pose_source)
        return list(dict.fromkeys(read_topics))

    def run(self, reader: LogReader, progress: Callable[[int, int], None] | None) -> LogIngestStats:
        """Read the log, write its frames, and return the statistics."""
        self.pool = ThreadPoolExecutor(max_workers=max(1, self.cfg.workers))
        try:
            self._stream(reader, progress)
        finally:
            self.pool.shutdown(wait=True, cancel_futures=True)
        return self._finish()

    def _stream(self, reader: LogReader, progress: Callable[[int, int], None] | None) -> None:
        n_read = 0
        for msg in reader.read(self.read_topics):
            n_read += 1
            if progress is not None and n_read % 50 == 0:
                progress(n_read, self.total)
            self.last_log_ns = max(self.last_log_ns, msg.log_ns)
            if not self._on_message(msg):
                continue  # a message that cannot make a waiting frame ready
            self._resolve(final=False)
            if self.done:
                break
        if not self.done:
            for c, d in self.pairer.finish():
                self._on_pair(c, d)
        self._resolve(final=True)
        self._flush(limit=0)

    def _on_message(self, msg: object) -> bool:
        """Dispatch one message; False when waiting frames need not be looked at again."""
        if isinstance(msg, TransformMsg):
            self._on_transform(msg)
        elif isinstance(msg, PoseMsg):
            if self.poses.use_topic and msg.topic == self.choice.pose_source:
                self.poses.add_pose(msg)
        elif isinstance(msg, CameraInfoMsg):
            return self._on_camera_info(msg)
        elif isinstance(msg, ImageMsg):
            return self._on_image(msg)
        return True

    def _on_transform(self, msg: TransformMsg) -> None:
        static = msg.static or msg.topic.rstrip("/") in self.static_topics
        self.tf.add(msg.parent, msg.child, msg.T, msg.stamp_ns, static)
        if not static:
            e = self.dynamic_edges.setdefault((msg.parent.lstrip("/"), msg.child.lstrip("/")), [msg.topic, 0])
            e[1] += 1

    def _on_camera_info(self, msg: CameraInfoMsg) -> bool:
        """The first colour camera info gives the intrinsics and the undistorter; the depth one is checked."""
        choice, cfg, stats = self.choice, self.cfg, self.stats
        if msg.topic == self.depth_info_topic:
            if self.intr is not None and not self.depth_K_checked:
                _check_depth_registered(msg, self.intr, choice)
                self.depth_K_checked = True
            return False
        if msg.topic != choice.info or self.info_seen is not None:
            if self.info_seen is not None and msg.topic == choice.info and list(msg.K) != list(self.info_seen.K):
                if "camera info changed during the log; the first one is used" not in stats.warnings:
                    stats.warnings.append("camera info changed during the log; the first one is used")
            return False
        self.info_seen = msg
        if cfg.intrinsics is None:
            self.intr = intrinsics_from_info(msg, choice.info or "camera info")
            self.writer.add_camera(self.camera, self.intr)
        if cfg.undistort:
            assert self.intr is not None  # given in the config, or just read from this message
            self.und = Undistorter(self.intr, msg.D, msg.distortion_model, choice.info or "")
            stats.undistorted = self.und.needed
        elif any(abs(x) > 1e-9 for x in msg.D):
            stats.warnings.append(f"{choice.info}: distortion {list(msg.D)} ignored (--no-undistort)")
        return True

    def _on_image(self, msg: ImageMsg) -> bool:
        """Colour (inside the --start/--end window) and depth images go to the pairer."""
        cfg, stats = self.cfg, self.stats
        if msg.topic == self.choice.rgb:
            stats.colour_messages += 1
            if self.first_colour_stamp is None:
                self.first_colour_stamp = msg.stamp_ns
            rel = (msg.stamp_ns - self.first_colour_stamp) * 1e-9
            if cfg.start_s is not None and rel < cfg.start_s:
                stats.drop("before --start")
                return False
            if cfg.end_s is not None and rel > cfg.end_s:
                stats.drop("after --end")
                return False
            pairs = self.pairer.push_colour(msg)
        else:
            stats.depth_messages += 1
            pairs = self.pairer.push_depth(msg)
        for c, d in pairs:
            self._on_pair(c, d)
        if stats.colour_messages == 200 and self.n_pairs == 0:
            _check_pair_clocks(self.pairer, self.choice)
        return True

    def _on_pair(self, c: ImageMsg, d: ImageMsg) -> None:
        self.n_pairs += 1
        if (self.n_pairs - 1) % max(1, self.cfg.stride):
            self.stats.drop("skipped by --stride")
            return
        self.waiting.append(_Pending(c, d))

    def _resolve(self, final: bool) -> None:
        """Give poses to waiting frames whose TF has arrived (and send them to encoding); drop the hopeless ones."""
        cfg, choice, stats, waiting = self.cfg, self.choice, self.stats, self.waiting
        while waiting and not self.done:
            p = waiting[0]
            if self.intr is None:
                if not final:
                    return
                raise InputError(f"camera info topic {choice.info} has no message; pass ingest.intrinsics")
            cam_frame = (cfg.camera_frame or p.colour.frame_id).lstrip("/")
            if not cam_frame:
                raise InputError(f"{choice.rgb}: images have an empty header frame_id; pass ingest.camera_frame NAME (the camera's TF frame)")
            try:
                T = self.poses.lookup(cam_frame, p.colour.stamp_ns)
            except TfLookupError as e:
                waited = (self.last_log_ns - p.colour.log_ns) * 1e-9
                if e.retry and not final and waited < cfg.tf_wait_s and len(waiting) < 2000:
                    return
                waiting.popleft()
                stats.drop("no pose at the image stamp (TF/pose would need extrapolation or is missing)")
                self.final_failures[str(e)] += 1
                _check_clocks(stats, self.final_failures, p, self.tf, self.poses, cam_frame, choice)
                continue
            waiting.popleft()
            if not np.all(np.isfinite(T)):
                stats.drop("non-finite pose")
                continue
            stats.world_frame, stats.camera_frame = self.poses.world_frame(cam_frame), cam_frame
            assert self.pool is not None  # run() made it
            fut = self.pool.submit(_encode, p.colour, p.depth, self.und, self.intr, cfg)
            self.inflight.append((fut, p.colour, p.depth, T))
            self._flush(limit=2 * max(1, cfg.workers))
            if cfg.max_frames is not None and stats.written + len(self.inflight) >= cfg.max_frames:
                self.done = True

    def _flush(self, limit: int) -> None:
        """Write encoded frames, in order, until at most ``limit`` are still being encoded."""
        while len(self.inflight) > limit:
            fut, c, d, T = self.inflight.popleft()
            rgb_bytes, ext, depth_png, depth = fut.result()
            self.writer.add_frame(rgb_encoded=(rgb_bytes, ext), depth_png=depth_png, T_world_cam=T, stamp_ns=c.stamp_ns,
                                  camera=self.camera, episode=self.episode,
                                  extra={"depth_stamp_ns": int(d.stamp_ns)} if d.stamp_ns != c.stamp_ns else None)
            if depth.dtype == np.uint16:
                self.stats.add_frame(c.stamp_ns, T, episode=self.episode, depth_mm=depth)
            else:
                self.stats.add_frame(c.stamp_ns, T, depth, self.episode)

    def _finish(self) -> LogIngestStats:
        """Count the pairer's drops, explain an empty result, and collect the warnings."""
        stats, tf = self.stats, self.tf
        for k, v in self.pairer.dropped.items():
            stats.drop(k, v)
        hint = _static_edge_hint(self.dynamic_edges, stats, self.choice)
        if stats.written == 0:
            _explain_nothing_written(stats, self.pairer, self.final_failures, tf, self.choice, hint)
        if hint:
            stats.warnings.append(hint)
        if tf.conflicts:
            stats.warnings.append("TF frames with two parents (the first one kept): " + ", ".join(sorted(tf.conflicts)))
        return stats.finish()


def _depth_info_topic(topics: list[TopicInfo], choice: TopicChoice) -> str | None:
    """The camera-info topic published beside the depth topic, if any (for the registration check)."""
    ns = choice.depth.rsplit("/", 1)[0]
    for cand in (f"{ns}/camera_info", f"{ns.rsplit('/', 1)[0]}/camera_info"):
        if cand != choice.info and any(t.name == cand for t in topics):
            return cand
    return None


def _check_depth_registered(msg: CameraInfoMsg, intr: Intrinsics, choice: TopicChoice) -> None:
    K = np.asarray(msg.K, dtype=np.float64).reshape(3, 3)
    if (msg.width, msg.height) != (intr.width, intr.height) or not np.allclose(K, intr.K, rtol=0.01, atol=1.0):
        raise InputError(
            f"{choice.depth}: depth camera info ({msg.topic}: {msg.width}x{msg.height}, fx={K[0, 0]:.1f}) differs from colour "
            f"({intr.width}x{intr.height}, fx={intr.fx:.1f}): depth is not registered to colour; record aligned depth "
            "(realsense align_depth:=true, Azure Kinect depth_to_rgb, ZED depth_registered) or pick it with topics.depth")


def _check_pair_clocks(pairer: StampPairer, choice: TopicChoice) -> None:
    if pairer.offsets_ns:
        off = float(np.median(pairer.offsets_ns)) * 1e-9
        if abs(off) > 1.0:
            raise InputError(
                f"{choice.rgb} and {choice.depth}: header stamps differ by {off:+.1f} s, they come from different clocks "
                "(sim time vs wall time?); fix the recording or raise ingest.sync_tolerance_ms if this is intended")


def _check_clocks(stats: LogIngestStats, failures: Counter, p: _Pending, tf: TfTree, poses: _PoseResolver,
                  cam_frame: str, choice: TopicChoice) -> None:
    """Fail early when the first frames all miss TF by far more than any latency: different clocks."""
    if stats.written or sum(failures.values()) != 50:
        return
    tree = poses.pose_tree if poses.use_topic else tf
    frame = "__pose_body__" if poses.use_topic else cam_frame
    try:
        span = tree.span(frame)
    except Exception:
        span = None
    if span is None:
        return
    t = p.colour.stamp_ns
    gap = min(abs(t - span[0]), abs(t - span[1])) * 1e-9
    if (t < span[0] or t > span[1]) and gap > 60:
        raise InputError(
            f"{choice.rgb}: image stamps ({t * 1e-9:.1f} s) and {'TF' if not poses.use_topic else choice.pose_source} stamps "
            f"({span[0] * 1e-9:.1f}-{span[1] * 1e-9:.1f} s) are {gap:.0f} s apart: they come from different clocks "
            "(sim time vs wall time?); fix the recording's use_sim_time")


def _static_edge_hint(edges: dict[tuple[str, str], list], stats: LogIngestStats, choice: TopicChoice) -> str | None:
    """When frames lack a pose and a "dynamic" TF edge has a single sample: a static transform on a
    channel whose name does not say so (only ``tf_static`` / ``static`` names are taken as static)."""
    lost = sum(v for k, v in stats.dropped.items() if k.startswith("no pose"))
    if not lost:
        return None
    single = [(p, c, t) for (p, c), (t, n) in edges.items() if n == 1]
    if not single:
        return None
    p, c, topic = single[0]
    others = f" (and {len(single) - 1} more edge(s) like it)" if len(single) > 1 else ""
    topics = sorted({t for _, _, t in single})
    return (f"{lost} frame(s) of {choice.rgb} got no pose: the TF edge {p} -> {c} on {topic} has one sample{others}, "
            f"so it is valid only at that instant; if it is a static transform, pass "
            + " ".join(f"--static-tf-topic {t}" for t in topics)
            + " (only channels named like tf_static are taken as static)")


def _explain_nothing_written(stats: LogIngestStats, pairer: StampPairer, failures: Counter, tf: TfTree,
                             choice: TopicChoice, hint: str | None = None) -> None:
    if stats.colour_messages == 0:
        raise InputError(f"{choice.rgb}: no colour message in the selected window (ingest.start_s/ingest.end_s?)")
    if stats.depth_messages == 0:
        raise InputError(f"{choice.depth}: no depth message in this log")
    if not any(k.startswith("no pose") for k in stats.dropped):
        _check_pair_clocks(pairer, choice)
        raise InputError(f"no colour image of {choice.rgb} has a depth image of {choice.depth} within the sync tolerance; "
                         "raise ingest.sync_tolerance_ms (ms) if the cameras are not hardware-synchronised")
    reason = failures.most_common(1)[0][0] if failures else "unknown"
    if hint:
        raise InputError(f"no frame got a pose: {hint}")
    raise InputError(f"no frame got a pose ({reason}); TF trees: {tf.describe() or 'none'}; choose ingest.fixed_frame, "
                     "ingest.camera_frame or topics.pose_source")
