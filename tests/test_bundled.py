"""The bundled policy, detector and scenes are found in the checkout and after a wheel install."""

from __future__ import annotations

import hashlib
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from lookaround_cli import bundled
from lookaround_cli.bench.config import QUICK, load_table1_config, resolve_path
from lookaround_cli.errors import InputError
from lookaround_cli.policy.checkpoint import load_policy, resolve_policy_path

REPO = Path(__file__).resolve().parents[1]


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if not (REPO / ".git").exists():
        pytest.skip("needs the git checkout to know which files are the project's")
    out = tmp_path_factory.mktemp("wheel")
    # build in a copy, so that the checkout gets no build/ or egg-info left behind
    src = out / "src"
    files = subprocess.run(["git", "-C", str(REPO), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                           check=True, capture_output=True).stdout.decode().split("\0")
    for f in filter(None, files):
        if f.startswith(("lookaround_cli/", "policies/", "data_samples/")) or f in ("pyproject.toml", "README.md"):
            (src / f).parent.mkdir(parents=True, exist_ok=True)
            (src / f).write_bytes((REPO / f).read_bytes())
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", str(src),
                        "-w", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = out.glob("lookaround-*.whl")
    return whl


def test_the_wheel_carries_the_bundled_files(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        data = "lookaround-0.1.0.data/data/share/lookaround/"
        for rel in ("policies/lookaround/policy.pt", "data_samples/detector/compact_source.pt",
                    "data_samples/detector/compact_source_long.pt", "data_samples/scenes/shifted-seed3/scene.json", "data_samples/scenes/shifted-seed3/mesh.ply"):
            assert data + rel in names, rel
            assert hashlib.sha256(z.read(data + rel)).hexdigest() == _sha(REPO / rel)
        meta = z.read("lookaround-0.1.0.dist-info/METADATA").decode()
    assert "License-Expression: MIT" in meta


def test_an_installed_prefix_is_found_without_the_checkout(wheel: Path, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    prefix = tmp_path / "prefix"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-compile", "--ignore-installed", "--prefix", str(prefix),
                        str(wheel)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    share = prefix / "share" / "lookaround"
    assert (share / "policies" / "lookaround" / "policy.pt").is_file()
    # as after `pip install` into an environment: no checkout next to the package
    monkeypatch.setattr(bundled, "CHECKOUT", tmp_path / "no-checkout")
    monkeypatch.setattr(sys, "prefix", str(prefix))
    monkeypatch.chdir(tmp_path)
    assert bundled.bundled_roots()[0] == share
    assert resolve_policy_path("lookaround") == share / "policies" / "lookaround" / "policy.pt"
    assert load_policy("lookaround").observation.size > 0
    cfg = load_table1_config(None, QUICK).resolved()
    assert Path(cfg.detector) == share / "data_samples" / "detector" / "compact_source.pt"
    assert Path(cfg.explore_scenes[0]) == share / "data_samples" / "scenes" / "shifted-seed3"
    # generator specs and unknown names are left as they are
    assert resolve_path("shifted:300") == "shifted:300"
    with pytest.raises(InputError, match="`policy` nowhere"):
        resolve_policy_path("nowhere")


def test_the_checkout_comes_first() -> None:
    assert bundled.bundled_roots()[0] == REPO
    assert resolve_policy_path("lookaround") == REPO / "policies" / "lookaround" / "policy.pt"
    assert bundled.find_bundled("data_samples/missing.pt") is None
    assert bundled.find_bundled(REPO / "pyproject.toml") is None  # absolute paths are not bundled names
