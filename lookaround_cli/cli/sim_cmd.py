"""``lookaround sim``: argument handling only (the work is in ``lookaround_cli.sim``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from lookaround_cli.cli.app import app
from lookaround_cli.cli.progress import console, progress_bar
from lookaround_cli.errors import InputError

sim_app = typer.Typer(help="Headless indoor simulator: generate or import scenes, record logs, sample test sets.",
                      no_args_is_help=True)
app.add_typer(sim_app, name="sim")


def _sim_config(seed: int, no_noise: bool, width: int, height: int, hfov: Optional[float], camera_height: Optional[float],
                pitch: Optional[float], actuation_noise: bool, turn_deg: float, shadows: Optional[bool],
                no_depth_noise: bool = False):
    from lookaround_cli.sim.agent import AgentConfig
    from lookaround_cli.sim.simulator import SimConfig

    if width < 8 or height < 8 or width > 4096 or height > 4096:
        raise InputError(f"--width/--height {width}x{height} must be within 8..4096")
    return SimConfig(width=width, height=height, hfov_deg=hfov, camera_height_m=camera_height, camera_pitch_deg=pitch,
                     agent=AgentConfig(actuation_noise=actuation_noise, turn_deg=turn_deg), noise=not no_noise,
                     depth_noise=False if no_depth_noise else None, shadows=shadows, seed=seed)


def _not_input(out: Path, *inputs: Optional[Path]) -> None:
    from lookaround_cli.io.output_dir import check_not_input

    check_not_input(out, inputs)


def _load_scene(path: Path):
    from lookaround_cli.sim.scene import Scene

    return Scene.load(path)


def _summary_table(title: str, rows: dict) -> None:
    t = Table(title=title, show_header=False)
    for k, v in rows.items():
        t.add_row(str(k), v if isinstance(v, str) else json.dumps(v))
    console.print(t)


@sim_app.command("scene")
def scene_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="Output scene folder."),
    seed: int = typer.Option(0, help="Random seed (same seed and style = same scene)."),
    style: str = typer.Option("source", help="Style family: source, target, shifted (source colours, target shapes, light, camera and noise), mild (source scenes, target light, camera and noise), plain, or the view-dependent family viewdep-source / viewdep-target."),
    rooms: Optional[int] = typer.Option(None, min=1, max=8, help="Number of rooms (default: the style's range)."),
    overwrite: bool = typer.Option(False, help="Replace an existing folder."),
) -> None:
    """Generate a furnished apartment and save it (scene.json, mesh.ply, nav.png, topdown.png)."""
    from lookaround_cli.sim.generator import GeneratorConfig, generate_apartment
    from lookaround_cli.sim.topdown import render_topdown

    scene = generate_apartment(seed, style, GeneratorConfig(rooms=rooms))
    scene.save(out, overwrite=overwrite, topdown=render_topdown(scene).image)
    _summary_table(f"scene → {out}", scene.summary())


@sim_app.command("import")
def import_cmd(
    mesh: Path = typer.Argument(..., help="Mesh file: .ply, .obj, .glb or .gltf."),
    out: Path = typer.Option(..., "--out", "-o", help="Output scene folder."),
    labels: Optional[Path] = typer.Option(None, help="Instance ids per face or per vertex (.npy or one integer per line)."),
    classes: Optional[Path] = typer.Option(None, help="Class table: JSON {id or name: category} or 'id category' lines."),
    label_property: Optional[str] = typer.Option(None, help="PLY property with instance ids (default: instance/objectId/label...)."),
    up_axis: str = typer.Option("auto", help="Up axis of the file: auto (glTF y, others z), y or z."),
    scale: float = typer.Option(1.0, help="Multiply coordinates by this (0.001 for millimetres)."),
    floor_z: Optional[float] = typer.Option(None, help="Floor height in metres after scaling (estimated when omitted)."),
    style: str = typer.Option("source", help="Style for lighting, camera and noise defaults."),
    overwrite: bool = typer.Option(False, help="Replace an existing folder."),
) -> None:
    """Turn a labelled mesh (a scan of your room) into a simulator scene."""
    from lookaround_cli.sim.topdown import render_topdown
    from lookaround_cli.sim.user_mesh import UserMeshOptions, load_user_mesh

    if scale <= 0:
        raise InputError(f"--scale must be positive, got {scale}")
    _not_input(out, mesh, labels, classes)
    scene = load_user_mesh(mesh, UserMeshOptions(labels, classes, label_property, up_axis, scale, floor_z, style))
    scene.save(out, overwrite=overwrite, topdown=render_topdown(scene).image)
    _summary_table(f"scene → {out}", scene.summary())


@sim_app.command("info")
def info_cmd(scene: Path = typer.Argument(..., help="Scene folder.")) -> None:
    """Print what a scene contains."""
    _summary_table(str(scene), _load_scene(scene).summary())


_STEPS_HELP = "Number of actions to record (frames = steps + 1)."


@sim_app.command("record")
def record_cmd(
    scene: Path = typer.Argument(..., help="Scene folder."),
    out: Path = typer.Option(..., "--out", "-o", help="Output: ROS 2 bag directory, or dataset folder with --format dataset."),
    policy: str = typer.Option("frontier", help="Goal policy: random-goals or frontier."),
    steps: int = typer.Option(200, min=1, help=_STEPS_HELP),
    fmt: str = typer.Option("ros2", "--format", help="ros2 (MCAP bag + ground_truth.json) or dataset."),
    compressed: bool = typer.Option(False, help="Colour as JPEG and depth as PNG compressedDepth CompressedImage (10x smaller logs)."),
    goal_interval: int = typer.Option(20, min=1, help="Steps between long-term goals."),
    seed: int = typer.Option(0, help="Seed of start pose, noise and goals."),
    no_noise: bool = typer.Option(False, "--no-noise", help="Noise-free colour and depth."),
    no_depth_noise: bool = typer.Option(False, "--no-depth-noise", help="Noise-free depth, noisy colour (Habitat's default)."),
    jpeg_quality: int = typer.Option(90, min=1, max=100, help="JPEG quality with --compressed."),
    width: int = typer.Option(320, help="Image width (px)."),
    height: int = typer.Option(240, help="Image height (px)."),
    hfov: Optional[float] = typer.Option(None, help="Horizontal field of view in degrees (default: the scene style's)."),
    camera_height: Optional[float] = typer.Option(None, help="Camera height in metres (default: the scene style's)."),
    pitch: Optional[float] = typer.Option(None, help="Downward camera tilt in degrees (default: the scene style's)."),
    turn_deg: float = typer.Option(30.0, help="Turn step in degrees."),
    actuation_noise: bool = typer.Option(False, help="Noisy forward steps and turns."),
    shadows: Optional[bool] = typer.Option(None, "--shadows/--no-shadows", help="Shadow rays (default: the scene style's)."),
    overwrite: bool = typer.Option(False, help="Replace an existing output."),
) -> None:
    """Drive the agent with a goal policy and record a robot log with ground truth."""
    from lookaround_cli.policy.record import record
    from lookaround_cli.sim.recorder import RecordConfig

    _not_input(out, scene)
    sc = _load_scene(scene)
    scfg = _sim_config(seed, no_noise, width, height, hfov, camera_height, pitch, actuation_noise, turn_deg, shadows, no_depth_noise)
    cfg = RecordConfig(steps=steps, policy=policy, goal_interval=goal_interval, fmt=fmt, compressed=compressed,
                       jpeg_quality=jpeg_quality, overwrite=overwrite)
    with progress_bar("record", unit="frames") as update:
        s = record(sc, out, scfg, cfg, progress=update)
    _summary_table(f"record → {s.out}", {"frames": s.frames, "ground-truth masks": s.annotations, "per class": s.per_class,
                                        "collisions": s.collisions, "path length m": round(s.path_length_m, 2),
                                        "explored m2": round(s.explored_m2, 1), "goals": s.goals})


@sim_app.command("testset")
def testset_cmd(
    scene: Path = typer.Argument(..., help="Scene folder."),
    out: Path = typer.Option(..., "--out", "-o", help="Output dataset folder."),
    n: int = typer.Option(100, "--n", min=1, help="Number of viewpoints."),
    min_objects: int = typer.Option(1, min=0, help="Viewpoints should show at least this many task objects."),
    seed: int = typer.Option(0, help="Seed of viewpoints and noise."),
    no_noise: bool = typer.Option(False, "--no-noise", help="Noise-free colour and depth."),
    no_depth_noise: bool = typer.Option(False, "--no-depth-noise", help="Noise-free depth, noisy colour."),
    width: int = typer.Option(320, help="Image width (px)."),
    height: int = typer.Option(240, help="Image height (px)."),
    hfov: Optional[float] = typer.Option(None, help="Horizontal field of view in degrees (default: the scene style's)."),
    camera_height: Optional[float] = typer.Option(None, help="Camera height in metres (default: the scene style's)."),
    pitch: Optional[float] = typer.Option(None, help="Downward camera tilt in degrees (default: the scene style's)."),
    overwrite: bool = typer.Option(False, help="Replace an existing output."),
) -> None:
    """Sample random navigable viewpoints with varied headings and write a dataset with ground truth."""
    from lookaround_cli.sim.recorder import write_testset

    _not_input(out, scene)
    sc = _load_scene(scene)
    scfg = _sim_config(seed, no_noise, width, height, hfov, camera_height, pitch, False, 30.0, None, no_depth_noise)
    with progress_bar("testset", unit="views") as update:
        s = write_testset(sc, out, n, scfg, min_objects, overwrite, progress=update)
    _summary_table(f"testset → {s.out}", {"views": s.frames, "ground-truth masks": s.annotations, "per class": s.per_class})


@sim_app.command("photos")
def photos_cmd(
    scene: Path = typer.Argument(..., help="Scene folder (a generated scene: object fronts are needed)."),
    out: Path = typer.Option(..., "--out", "-o", help="Output dataset folder."),
    n: int = typer.Option(100, "--n", min=1, help="Number of photo-like views."),
    seed: int = typer.Option(0, help="Seed of viewpoints and noise."),
    eye_height: tuple[float, float] = typer.Option((1.45, 1.75), help="Camera height range in metres (a standing person)."),
    hfov: float = typer.Option(65.0, help="Horizontal field of view in degrees (a phone camera)."),
    max_angle: float = typer.Option(50.0, help="Largest angle to the object's front in degrees (45 = three-quarter view)."),
    fill: tuple[float, float] = typer.Option((0.25, 0.95), help="Range of the object's share of the image (larger of width and height)."),
    min_visible: float = typer.Option(0.85, help="Smallest visible fraction of the object's silhouette (unoccluded)."),
    no_noise: bool = typer.Option(False, "--no-noise", help="Noise-free colour and depth."),
    width: int = typer.Option(320, help="Image width (px)."),
    height: int = typer.Option(240, help="Image height (px)."),
    overwrite: bool = typer.Option(False, help="Replace an existing output."),
) -> None:
    """Photo-like views (eye height, front or three-quarter, untruncated, unoccluded), as internet photos are: a detector's pretraining data."""
    from lookaround_cli.sim.photo_views import PhotoViewConfig, write_photoset

    sc = _load_scene(scene)
    scfg = _sim_config(seed, no_noise, width, height, hfov, None, None, False, 30.0, None)
    cfg = PhotoViewConfig(eye_height_m=(eye_height[0], eye_height[1]), hfov_deg=hfov, max_front_angle_deg=max_angle, fill=(fill[0], fill[1]),
                          min_visible=min_visible)
    with progress_bar("photos", unit="views") as update:
        s = write_photoset(sc, out, n, cfg, scfg, overwrite=overwrite, progress=update)
    _summary_table(f"photos → {s['out']}", {"views": s["frames"], "ground-truth masks": s["annotations"], "subjects": s["subjects"]})


@sim_app.command("render")
def render_cmd(
    scene: Path = typer.Argument(..., help="Scene folder."),
    out: Path = typer.Option(..., "--out", "-o", help="Folder for the pictures."),
    n: int = typer.Option(4, "--n", min=1, max=64, help="Number of random views."),
    seed: int = typer.Option(0, help="Seed of the views."),
    no_noise: bool = typer.Option(False, "--no-noise", help="Noise-free colour and depth."),
    width: int = typer.Option(320, help="Image width (px)."),
    height: int = typer.Option(240, help="Image height (px)."),
) -> None:
    """Render random views as pictures (RGB, depth, instances) to look at."""
    from lookaround_cli.sim.pictures import write_frame_pictures
    from lookaround_cli.sim.recorder import sample_viewpoints
    from lookaround_cli.sim.simulator import Simulator

    _not_input(out, scene)
    sc = _load_scene(scene)
    sim = Simulator(sc, _sim_config(seed, no_noise, width, height, None, None, None, False, 30.0, None))
    import numpy as np

    views = sample_viewpoints(sc, sim, n, np.random.default_rng(seed), min_objects=2)
    files = write_frame_pictures(sim, [s for s, _ in views], out)
    console.print(f"wrote {len(files)} pictures to {out}")
