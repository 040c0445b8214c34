"""config_override.override: the one way every command and config file changes a config."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest

from lookaround_cli.config_override import override
from lookaround_cli.detection.config import LossConfig
from lookaround_cli.detection.engine import TrainConfig
from lookaround_cli.errors import InputError
from lookaround_cli.labeling.config import LabelConfig
from lookaround_cli.mapping.config import MapConfig


@dataclass(frozen=True)
class _Inner:
    size: float = 1.0
    name: str = "a"


@dataclass(frozen=True)
class _Outer:
    count: int = 1
    ratio: float | None = 0.5
    names: tuple[str, ...] = ("x",)
    where: Path = Path("here")
    inner: _Inner = field(default_factory=_Inner)
    flag: bool = False

    def __post_init__(self) -> None:
        if self.count < 0:
            raise ValueError(f"count must be >= 0, got {self.count}")


def test_values_set_nested_tables_merge_and_dashes_are_underscores() -> None:
    out = override(_Outer(inner=_Inner(name="b")), {"count": 3, "inner": {"size": 2}, "names": ["p", "q"], "where": "there"})
    assert out == _Outer(count=3, names=("p", "q"), where=Path("there"), inner=_Inner(size=2, name="b"))
    assert override(_Outer(), {"ratio": None}).ratio is None
    lab = override(LabelConfig(), {"min-area": 50, "map": {"class-rule": "mean"}})
    assert lab.min_area == 50 and isinstance(lab.min_area, int)  # an int stays an int (recorded configs unchanged)
    assert lab.map == MapConfig(class_rule="mean")
    assert override(LabelConfig(), LabelConfig().to_dict()) == LabelConfig()
    base = _Outer()
    assert override(base, {}) is base


def test_unknown_keys_name_the_key_and_the_known_ones() -> None:
    with pytest.raises(InputError, match=r"f\.toml: unknown option\(s\) bogus \(known: count, flag, inner, names, ratio, where\)"):
        override(_Outer(), {"bogus": 1}, "f.toml")
    with pytest.raises(InputError, match=r"unknown option\(s\) map\.voxel \(known in map: .*voxel_size"):
        override(LabelConfig(), {"map": {"voxel": 0.1}}, "f.toml")


@pytest.mark.parametrize("values, message", [
    ({"count": 2.5}, "count must be an integer, got 2.5"),
    ({"count": True}, "count must be an integer, got True"),
    ({"ratio": "x"}, "ratio must be a number or null, got 'x'"),
    ({"flag": 1}, "flag must be true or false, got 1"),
    ({"names": "p"}, r"names must be a list of strings, got 'p'"),
    ({"names": ["p", 2]}, r"names\[1\] must be a string, got 2"),
    ({"inner": 3}, "inner must be a table, got 3"),
    ({"inner": {"size": "big"}}, "inner.size must be a number, got 'big'"),
])
def test_wrong_types_are_refused_naming_the_key(values: dict, message: str) -> None:
    with pytest.raises(InputError, match=f"^opts: {message}$"):
        override(_Outer(), values, "opts")


def test_the_configs_own_checks_run_and_name_where() -> None:
    with pytest.raises(InputError, match="^opts: count must be >= 0, got -1$"):
        override(_Outer(), {"count": -1}, "opts")
    with pytest.raises(InputError, match=r"^c\.toml: map: voxel_size must be > 0 m, got -1$"):
        override(LabelConfig(), {"map": {"voxel_size": -1}}, "c.toml")


def test_flat_keys_reach_the_nested_configs_of_the_finetune_config() -> None:
    cfg = override(TrainConfig(), {"lr": 5e-4, "brightness": 0.5, "use-triplet": False, "losses": {"soft_alpha": 0.2}})
    assert cfg.lr == 5e-4 and cfg.augment.brightness == 0.5
    assert cfg.losses == LossConfig(use_triplet=False, soft_alpha=0.2)
    cfg = override(TrainConfig(), {"losses": LossConfig(triplet_margin=1.0), "use_soft": False})
    assert cfg.losses == LossConfig(triplet_margin=1.0, use_soft=False)
    with pytest.raises(InputError, match=r"unknown option\(s\) learning_rate \(known: .*brightness.*soft_alpha"):
        override(TrainConfig(), {"learning_rate": 1})
    # without the class's flat list, a nested field is not a top-level key
    with pytest.raises(InputError, match="unknown option"):
        override(TrainConfig(), {"brightness": 0.5}, flat=())
