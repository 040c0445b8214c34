"""The README's "your own recording" walkthrough runs as shown, on the real recording in ../shared/data.

The commands are read from the README's block (one source of truth) and run one by one with bash,
from a folder laid out like the checkout (``data_samples/`` beside it, ``../shared/data`` above it),
so nothing is written into the repository. Each step is checked for what the README says it writes.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
HEADING = "## Your own recording in five commands"


def walkthrough_commands(readme: str) -> list[str]:
    """The ``lookaround`` lines of the first ``bash`` block under the walkthrough's heading."""
    section = readme.split(HEADING, 1)[1]
    block = re.search(r"```bash\n(.*?)```", section, re.S)
    assert block, f"README.md: no ```bash block under {HEADING!r}"
    lines = [ln.split("  #")[0].strip() for ln in block.group(1).replace("\\\n", " ").splitlines()]
    return [ln for ln in lines if ln and not ln.startswith("#")]


def test_the_walkthrough_block_is_the_pipeline() -> None:
    cmds = walkthrough_commands((ROOT / "README.md").read_text())
    steps = [c.split()[1] for c in cmds]
    assert steps == ["info", "ingest", "detect", "label", "finetune", "eval"], steps
    assert all(c.startswith("lookaround ") for c in cmds)


def test_readme_walkthrough_runs_as_shown(shared_data: Path, tmp_path: Path) -> None:
    cmds = walkthrough_commands((ROOT / "README.md").read_text())
    # the checkout's layout: repo/data_samples and ../shared/data, as the README's paths expect
    repo = tmp_path / "repo"
    repo.mkdir()
    (repo / "data_samples").symlink_to(ROOT / "data_samples")
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "data").symlink_to(shared_data)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
           "OMP_NUM_THREADS": "1", "COLUMNS": "120"}
    outputs = {}
    for cmd in cmds:
        res = subprocess.run(["bash", "-c", cmd], cwd=repo, env=env, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, f"`{cmd}` failed ({res.returncode}):\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}"
        outputs[cmd.split()[1]] = " ".join((res.stdout + res.stderr).split())  # unwrapped
    # what the README says each step writes
    ingest = next(c for c in cmds if c.split()[1] == "ingest").split()
    ds = repo / ingest[ingest.index("--out") + 1]
    frames = [json.loads(ln) for ln in (ds / "frames.jsonl").read_text().splitlines()]
    assert 10 <= len(frames) <= 211 and all(len(f["T_world_cam"]) == 16 for f in frames)
    assert all((ds / f["rgb"]).is_file() and (ds / f["depth"]).is_file() for f in frames)
    detect = next(c for c in cmds if c.split()[1] == "detect").split()
    name = detect[detect.index("--detector") + 1]
    assert (ds / "detections" / name).is_dir() and "detections imported" in outputs["detect"]
    label = next(c for c in cmds if c.split()[1] == "label").split()
    method = label[label.index("--method") + 1] if "--method" in label else "reconciliation"
    labels = json.loads((ds / "labels" / f"{method}.json").read_text())
    real = [a for a in labels["annotations"] if not a.get("iscrowd")]
    assert real, "label wrote no pseudo-labels on the walkthrough's recording"
    assert {a["instance_id"] for a in real} and all(len(a["class_probs"]) == len(labels["categories"]) + 1 for a in real)
    assert list((ds / "maps" / method).glob("*.png")), "label wrote no pictures"
    finetune = next(c for c in cmds if c.split()[1] == "finetune").split()
    run = repo / finetune[finetune.index("--out") + 1]
    assert (run / "model.pt").is_file()
    report = next((ds / "reports").glob("consistency-*/consistency.json"))
    summary = json.loads(report.read_text())["summary"]
    assert 0 <= summary["consistency"] <= 1 and "no ground truth used" in outputs["eval"]
