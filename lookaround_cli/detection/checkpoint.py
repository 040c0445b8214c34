"""Detector checkpoints: safe loading (``weights_only=True``), atomic saving, hashing, hub weights.

Our checkpoint is a ``torch.save``'d dict::

    format: "lookaround-detector", version: 1
    model_config: ModelConfig.to_dict()       (architecture, class names, head sizes, thresholds)
    model: state_dict                          (float32, or float16 when exported with half=True)
    + for training checkpoints: optimizer, scheduler, epoch, step, config (resolved TrainConfig),
      rng (seed bookkeeping), best (the best/last rule and its metric)

A plain torchvision ``state_dict`` (e.g. a COCO checkpoint) loads too when the architecture is
given; a 91-way box predictor is taken to be COCO's label space.
"""

from __future__ import annotations

import hashlib
import io
import os
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from lookaround_cli.detection.config import LossConfig, ModelConfig, default_config, resolve_arch
from lookaround_cli.errors import InputError
from lookaround_cli.io.atomic import write_bytes_atomic

FORMAT = "lookaround-detector"
VERSION = 1
HUB_TIMEOUT_S = 15.0


def file_sha256(path: Path | str, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            b = f.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def save_checkpoint(path: Path | str, payload: dict[str, Any]) -> Path:
    """``torch.save`` ``payload`` to ``path`` atomically (a crash leaves the old file or none)."""
    buf = io.BytesIO()
    torch.save(payload, buf)
    write_bytes_atomic(path, buf.getvalue())
    return Path(path)


#: First bytes of the files ``torch.save`` writes: a zip archive (since torch 1.6), or the legacy
#: format's pickled magic number (protocol 2).
_TORCH_MAGIC = (b"PK\x03\x04", b"\x80\x02")


def torch_load_safe(path: Path | str, what: str = "checkpoint") -> Any:
    """``torch.load`` with ``weights_only=True``, every failure as one line that says what the file is.

    Never suggests ``weights_only=False`` (torch's advice): loading arbitrary pickles runs code.

    Args:
        path: the file.
        what: what the file should be, for messages ("checkpoint", "goal policy").

    Raises:
        InputError: missing or empty file, not a torch file at all, damaged, or one that holds
            Python objects beyond tensors and plain containers.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: {what} not found")
    with open(path, "rb") as f:
        head = f.read(4)
    if not head:
        raise InputError(f"{path}: file is empty, not a torch {what}")
    if not head.startswith(_TORCH_MAGIC):
        raise InputError(f"{path}: not a torch {what} (a file written by torch.save starts with a zip or pickle header; "
                         f"this one starts with {head!r})")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - zip, pickle and torch errors of many kinds: all a bad input file
        text = str(e)
        if "Unsupported global" in text:
            glob = next((ln.split("GLOBAL", 1)[1].split()[0] for ln in text.splitlines() if "GLOBAL" in ln), "a Python class")
            raise InputError(f"{path}: the {what} holds Python objects beyond tensors ({glob}), which are not loaded (unpickling "
                             "them could run code); save the weights alone: torch.save(model.state_dict(), PATH)") from None
        raise InputError(f"{path}: damaged or truncated torch {what} ({type(e).__name__}); copy it again or re-save it") from None


def read_checkpoint(path: Path | str) -> dict[str, Any]:
    """Load a checkpoint file safely (tensors and plain containers only).

    Raises:
        InputError: missing/unreadable file, or one that needs unsafe unpickling.
    """
    path = Path(path)
    obj = torch_load_safe(path, "checkpoint")
    if not isinstance(obj, dict):
        raise InputError(f"{path}: expected a dict (state_dict or lookaround checkpoint), got {type(obj).__name__}")
    return obj


def load_model_weights(model: nn.Module, state: dict[str, torch.Tensor], where: str) -> None:
    """Load ``state`` into ``model``: strict, except that the triplet projection head may be absent
    (stock checkpoints) and BatchNorm ``num_batches_tracked`` counters may be absent.

    Raises:
        InputError: unexpected or missing keys, or shape mismatches (e.g. another class count).
    """
    own = model.state_dict()
    state = {k: (v.float() if v.is_floating_point() and own.get(k) is not None and own[k].is_floating_point() else v)
             for k, v in state.items()}
    for k, v in state.items():
        if k in own and own[k].shape != v.shape:
            hint = ""
            if "cls_score" in k or "mask_fcn_logits" in k or "bbox_pred" in k:
                hint = f" (the checkpoint has {v.shape[0] if 'bbox' not in k else v.shape[0] // 4} outputs: another class list?)"
            raise InputError(f"{where}: weight {k} has shape {tuple(v.shape)}, the model expects {tuple(own[k].shape)}{hint}")
    result = model.load_state_dict(state, strict=False)
    missing = [k for k in result.missing_keys if ".embed_head." not in k and not k.endswith("num_batches_tracked")]
    unexpected = [k for k in result.unexpected_keys if not k.endswith("num_batches_tracked")]
    if unexpected:
        raise InputError(f"{where}: {len(unexpected)} unexpected weight(s), e.g. {unexpected[0]}: another architecture? (pass `arch`)")
    if missing:
        raise InputError(f"{where}: {len(missing)} missing weight(s), e.g. {missing[0]}: another architecture? (pass `arch`)")


@dataclass
class LoadedWeights:
    """What a checkpoint says about the detector, and its weights.

    Attributes:
        model_config: how to build the model.
        state: the model state_dict.
        sha256: hex SHA-256 of the checkpoint file (the cache key's weight identity).
        source: the path (or ``torchvision:ENUM`` for hub weights).
        payload: the whole checkpoint dict (training state, metadata) for our checkpoints.
    """

    model_config: ModelConfig
    state: dict[str, torch.Tensor]
    sha256: str
    source: str
    payload: dict[str, Any] = field(default_factory=dict)


def _coco_names() -> tuple[str, ...]:
    from torchvision.models.detection import MaskRCNN_ResNet50_FPN_Weights

    return tuple(MaskRCNN_ResNet50_FPN_Weights.COCO_V1.meta["categories"][1:])


def load_weights(weights: str | Path, arch: str | None = None, class_names: tuple[str, ...] | None = None,
                 overrides: dict[str, Any] | None = None) -> LoadedWeights:
    """Read detector weights from a file, or from torchvision's hub for ``"DEFAULT"``.

    Args:
        weights: a checkpoint path, or ``"DEFAULT"`` (torchvision's COCO weights of ``arch``;
            needs the network or torch's hub cache).
        arch: architecture for plain state dicts and ``DEFAULT`` (ours record it themselves).
        class_names: class names for a plain state dict that is not 91-way COCO.
        overrides: ModelConfig fields to change (e.g. ``min_size``, ``box_score_thresh``).

    Raises:
        InputError: unreadable file, unknown architecture, offline hub, class-count mismatch.
    """
    overrides = dict(overrides or {})
    if str(weights).upper() == "DEFAULT":
        return _hub_weights(arch or "maskrcnn_resnet50_fpn", overrides)
    path = Path(weights)
    obj = read_checkpoint(path)
    sha = file_sha256(path)
    if obj.get("format") == FORMAT:
        if int(obj.get("version", 0)) > VERSION:
            raise InputError(f"{path}: checkpoint version {obj['version']} is newer than this lookaround; upgrade")
        cfg = ModelConfig.from_dict(obj["model_config"])
        if arch is not None and resolve_arch(arch) != cfg.arch:
            raise InputError(f"{path}: the checkpoint is a {cfg.arch}, not {resolve_arch(arch)}; drop `arch`")
        if overrides:
            cfg = cfg.replace(**overrides)
        return LoadedWeights(cfg, obj["model"], sha, str(path), obj)
    state = obj.get("model", obj) if isinstance(obj.get("model"), dict) else obj
    if not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise InputError(f"{path}: neither a lookaround checkpoint nor a state_dict")
    key = "roi_heads.box_predictor.cls_score.weight"
    if key not in state:
        raise InputError(f"{path}: no {key}: not a Faster/Mask R-CNN state_dict")
    n_out = int(state[key].shape[0])
    if class_names is None:
        if n_out != 91:
            raise InputError(f"{path}: a {n_out - 1}-class state_dict without class names; pass `class_names`")
        class_names = _coco_names()
    if len(class_names) != n_out - 1:
        raise InputError(f"{path}: the state_dict has {n_out - 1} classes, `class_names` gives {len(class_names)}")
    if arch is None:
        arch = "maskrcnn_resnet50_fpn_v2" if any(".conv5." in k or "box_head.0.0" in k for k in state) else "maskrcnn_resnet50_fpn"
    cfg = default_config(arch, tuple(class_names), **overrides)
    return LoadedWeights(cfg, state, sha, str(path))


def _hub_weights(arch: str, overrides: dict[str, Any]) -> LoadedWeights:
    """torchvision's COCO weights for ``arch``, from torch's hub cache or the network (with a timeout)."""
    from torchvision.models.detection import MaskRCNN_ResNet50_FPN_V2_Weights, MaskRCNN_ResNet50_FPN_Weights

    arch = resolve_arch(arch)
    enums = {"maskrcnn_resnet50_fpn": MaskRCNN_ResNet50_FPN_Weights.DEFAULT,
             "maskrcnn_resnet50_fpn_v2": MaskRCNN_ResNet50_FPN_V2_Weights.DEFAULT}
    if arch not in enums:
        raise InputError(f"`weights` DEFAULT: torchvision has no COCO weights for {arch}; pass a checkpoint file "
                         "(e.g. data_samples/detector/compact_source.pt)")
    w = enums[arch]
    fname = os.path.basename(w.url)
    cached = Path(torch.hub.get_dir()) / "checkpoints" / fname
    if not cached.is_file():
        old = socket.getdefaulttimeout()
        socket.setdefaulttimeout(HUB_TIMEOUT_S)
        try:
            torch.hub.load_state_dict_from_url(w.url, progress=True, check_hash=True)
        except Exception as e:
            raise InputError(f"`weights` DEFAULT: cannot download {w.url} ({type(e).__name__}); offline? download it on a "
                             f"connected machine into {cached.parent}/ or pass `weights` PATH") from None
        finally:
            socket.setdefaulttimeout(old)
    state = torch.load(cached, map_location="cpu", weights_only=True)
    cfg = default_config(arch, tuple(w.meta["categories"][1:]), **overrides)
    return LoadedWeights(cfg, state, file_sha256(cached), f"torchvision:{w}")


def build_from_weights(loaded: LoadedWeights, loss_config: LossConfig | None = None,
                       class_names: tuple[str, ...] | None = None, overrides: dict[str, Any] | None = None) -> nn.Module:
    """Build the model of ``loaded.model_config`` and load its weights (in eval mode, on the CPU).

    Args:
        loaded: the weights.
        loss_config: training losses.
        class_names: build the model for these classes instead (the class-specific head rows are
            re-indexed by name with :func:`subset_class_heads`; for fine-tuning in the task space).
        overrides: ModelConfig fields to change (e.g. ``frozen_bn``).
    """
    from lookaround_cli.detection.class_map import ClassMap
    from lookaround_cli.detection.models import build_detector

    cfg = loaded.model_config
    state = loaded.state
    if overrides:
        cfg = cfg.replace(**overrides)
    if class_names is not None and tuple(class_names) != cfg.class_names:
        cmap = ClassMap.from_names(cfg.class_names, tuple(class_names), require_match=False)
        cfg = cfg.replace(class_names=tuple(class_names))
        model = build_detector(cfg, loss_config)
        state = subset_class_heads(state, cmap, model.state_dict())
    else:
        model = build_detector(cfg, loss_config)
    load_model_weights(model, state, loaded.source)
    model.model_config = cfg
    return model.eval()


_CLASS_ROW_KEYS = {
    "roi_heads.box_predictor.cls_score.weight": 1, "roi_heads.box_predictor.cls_score.bias": 1,
    "roi_heads.box_predictor.bbox_pred.weight": 4, "roi_heads.box_predictor.bbox_pred.bias": 4,
    "roi_heads.mask_predictor.mask_fcn_logits.weight": 1, "roi_heads.mask_predictor.mask_fcn_logits.bias": 1,
}


def subset_class_heads(state: dict[str, torch.Tensor], class_map: Any, own: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Re-index the class-specific head rows of ``state`` (source label space) to the task classes.

    Background and every task class fed by a source class keep their pretrained rows (the first
    source class when several feed one); task classes no source class feeds keep ``own``'s rows
    (the new model's initialisation). So a COCO detector fine-tuned on the six task classes starts
    from its COCO classifier for them.

    Args:
        state: checkpoint state dict (S+1 classes).
        class_map: :class:`~lookaround_cli.detection.class_map.ClassMap` source -> task.
        own: the new model's state dict (K+1 classes).
    """
    k1 = class_map.num_task_classes + 1
    src_of = [0] + [next((s for s, t in enumerate(class_map.index) if t == k), -1) for k in range(1, k1)]
    out = dict(state)
    for key, per in _CLASS_ROW_KEYS.items():
        if key not in state:
            continue
        old = state[key]
        new = own[key].clone().to(old.dtype)
        for k, s in enumerate(src_of):
            if s >= 0:
                new[k * per:(k + 1) * per] = old[s * per:(s + 1) * per]
        out[key] = new
    return out


def model_payload(model: nn.Module, cfg: ModelConfig, half: bool = False, **extra: Any) -> dict[str, Any]:
    """A checkpoint dict for ``model`` (optionally with float16 weights, for small exports)."""
    state = {k: (v.detach().cpu().half() if half and v.is_floating_point() else v.detach().cpu())
             for k, v in _unwrap(model).state_dict().items()}
    return {"format": FORMAT, "version": VERSION, "model_config": cfg.to_dict(), "model": state, **extra}


def export_checkpoint(src: Path | str, dst: Path | str, half: bool = True) -> Path:
    """Copy a checkpoint's model (config, weights, training summary) without optimiser state,
    optionally with float16 weights (half the size; loading casts back to float32)."""
    obj = read_checkpoint(src)
    if obj.get("format") != FORMAT:
        raise InputError(f"{src}: not a lookaround checkpoint")
    state = {k: (v.half() if half and v.is_floating_point() else v) for k, v in obj["model"].items()}
    out = {"format": FORMAT, "version": VERSION, "model_config": obj["model_config"], "model": state}
    if "training" in obj:
        out["training"] = obj["training"]
    out["stored_dtype"] = "float16" if half else "float32"
    return save_checkpoint(dst, out)


def _unwrap(model: nn.Module) -> nn.Module:
    return model.module if hasattr(model, "module") and isinstance(model.module, nn.Module) else model
