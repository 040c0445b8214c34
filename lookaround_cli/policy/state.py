"""What the robot knows during an episode: its occupancy grid, its semantic voxel map, its path.

Both maps are built only from the robot's own depth, poses and detections: the occupancy grid
(:class:`~lookaround_cli.mapping.occupancy.OccupancyGrid`) and the semantic voxel map
(:class:`~lookaround_cli.mapping.voxel_map.SemanticVoxelMap`, the one implementation the
``label`` step uses too). Derived quantities (instances, disagreement, SEAL/curiosity counts) are
computed lazily and cached until the next frame.
"""

from __future__ import annotations

import math

import numpy as np

from lookaround_cli.geometry.camera import Intrinsics
from lookaround_cli.mapping.config import MapConfig
from lookaround_cli.mapping.disagreement import TopDownMap, instance_disagreement, topdown_disagreement
from lookaround_cli.mapping.instances import Instances, extract_instances
from lookaround_cli.mapping.occupancy import OccupancyConfig, OccupancyGrid
from lookaround_cli.mapping.voxel_map import SemanticVoxelMap, VoxelObservation


def yaw_of_camera(T_world_cam: np.ndarray) -> float:
    """Heading (rad, from +x towards +y) of the camera's optical axis projected on the floor."""
    f = np.asarray(T_world_cam, np.float64)[:3, 2]
    return math.atan2(f[1], f[0])


class ExplorationMap:
    """The robot's maps during one episode.

    Args:
        num_classes: K (task classes).
        map_config: voxel map settings.
        occupancy_config: occupancy grid settings.
        floor_z: floor height (m).
        start_xy: (2,) first robot position (m); the grid is centred on it.
        agent_radius_m: body radius (m): the disc under the robot counts as explored.
    """

    def __init__(self, num_classes: int, map_config: MapConfig, occupancy_config: OccupancyConfig, floor_z: float,
                 start_xy: np.ndarray, agent_radius_m: float = 0.18) -> None:
        self.num_classes = int(num_classes)
        self.map_config = map_config
        self.grid = OccupancyGrid(occupancy_config, center=(float(start_xy[0]), float(start_xy[1])), floor_z=floor_z)
        self.voxels = SemanticVoxelMap(num_classes, map_config)
        self.agent_radius_m = float(agent_radius_m)
        self.trajectory: list[tuple[float, float, float]] = []
        self._version = 0
        self._cache: dict[str, object] = {}

    # ---------------------------------------------------------------------------- updates
    def add_frame(self, depth: np.ndarray, intr: Intrinsics, T_world_cam: np.ndarray, xy_yaw: tuple[float, float, float],
                  voxel_obs: VoxelObservation | None) -> None:
        """Add one frame.

        Args:
            depth: (H, W) float32 depth (m), 0 = invalid.
            intr: its intrinsics.
            T_world_cam: (4, 4) camera pose.
            xy_yaw: robot base pose (m, m, rad).
            voxel_obs: the frame's detections voxelised (``observe_frame``), or None for none.
        """
        self.grid.integrate(depth, intr, T_world_cam)
        self.grid.mark_visited(np.array(xy_yaw[:2], float), self.agent_radius_m)
        if voxel_obs is not None:
            self.voxels.add_observation(voxel_obs)
        self.voxels.frames_added += 1
        self.trajectory.append((float(xy_yaw[0]), float(xy_yaw[1]), float(xy_yaw[2])))
        self._version += 1
        self._cache.clear()

    def add_voxel_observation(self, voxel_obs: VoxelObservation) -> None:
        """Add the detections of a frame already given to :meth:`add_frame` (with ``voxel_obs=None``).

        The voxel map is independent of the occupancy grid, so a frame's detections may come after
        later frames' depth (:class:`~lookaround_cli.policy.explorer.Explorer` batches them);
        added in frame order, the map is the same.
        """
        self.voxels.add_observation(voxel_obs)
        self._version += 1
        self._cache.clear()

    def mark_collision(self, xy: np.ndarray, yaw: float) -> None:
        """Block the cells ahead of a robot that bumped into something its depth did not show."""
        self.grid.mark_collision(np.asarray(xy, float), yaw, self.agent_radius_m)
        self._version += 1
        self._cache.clear()

    # ---------------------------------------------------------------------------- derived
    def _memo(self, name: str, fn):
        if name not in self._cache:
            self._cache[name] = fn()
        return self._cache[name]

    def instances(self) -> Instances:
        """The voxel map's instances (26-connected same-class components)."""
        return self._memo("instances", lambda: extract_instances(self.voxels))

    def instance_scores(self) -> np.ndarray:
        """(U,) disagreement (entropy, nats) of each instance."""
        return self._memo("scores", lambda: instance_disagreement(self.instances()))

    def disagreement_map(self) -> TopDownMap:
        """The top-down disagreement map at ``map_config.topdown_cell`` over all instances (the reward's map)."""
        return self._memo("dmap", lambda: topdown_disagreement(self.instances(), self.instance_scores(),
                                                               cell=self.map_config.topdown_cell))

    def disagreement_total(self) -> float:
        """The paper's reward ``sum_ij H_t[i, j]`` (cell sum, nats, 5 cm cells by default)."""
        return self._memo("dtotal", lambda: self.disagreement_map().total())

    def disagreement_m2(self) -> float:
        """``sum_ij H_t[i, j]`` times the cell area: nats x m^2, independent of the cell size."""
        return self.disagreement_total() * self.map_config.topdown_cell ** 2

    def disagreement_on_grid(self) -> TopDownMap:
        """The disagreement map on the occupancy grid's cells (same origin, cell and shape)."""
        g = self.grid
        return self._memo("dgrid", lambda: topdown_disagreement(self.instances(), self.instance_scores(), cell=g.cell_m,
                                                                origin=g.origin, shape=g.shape))

    def instance_footprint_on_grid(self) -> np.ndarray:
        """(H, W) bool occupancy-grid cells under any instance (confident or not)."""
        def fn() -> np.ndarray:
            inst = self.instances()
            ones = np.ones(len(inst))
            g = self.grid
            return topdown_disagreement(inst, ones, cell=g.cell_m, origin=g.origin, shape=g.shape).values > 0
        return self._memo("foot", fn)

    def seal_voxels(self, threshold: float = 0.9) -> int:
        """Voxels whose best object-class score exceeds ``threshold`` (SEAL's reward)."""
        def fn() -> int:
            v = self.voxels.voxels()
            if len(v) == 0:
                return 0
            return int((v.prob_max[:, 1:].max(axis=1) > threshold).sum())
        return self._memo(f"seal{threshold}", fn)

    def inconsistent_voxels(self, min_prob: float = 0.5) -> int:
        """Voxels predicted as two or more object classes (each with probability >= ``min_prob``)."""
        def fn() -> int:
            v = self.voxels.voxels()
            if len(v) == 0:
                return 0
            return int(((v.prob_max[:, 1:] >= min_prob).sum(axis=1) >= 2).sum())
        return self._memo(f"cur{min_prob}", fn)

    def explored_m2(self) -> float:
        return self.grid.explored_area_m2()

    def path_length_m(self) -> float:
        if len(self.trajectory) < 2:
            return 0.0
        xy = np.asarray(self.trajectory)[:, :2]
        return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())

    def metrics(self) -> dict[str, float]:
        """Summary numbers of the maps (for logs and evaluation)."""
        return {"disagreement": self.disagreement_total(), "disagreement_m2": self.disagreement_m2(),
                "explored_m2": self.explored_m2(), "instances": float(len(self.instances())),
                "voxels": float(len(self.voxels)), "seal_voxels": float(self.seal_voxels()),
                "inconsistent_voxels": float(self.inconsistent_voxels()), "path_m": self.path_length_m()}
