"""geometry.grid2d: the one world <-> cell indexing of the robot's occupancy grid and the simulator's NavGrid."""

from __future__ import annotations

import numpy as np

from lookaround_cli.geometry.grid2d import cell_to_world, world_to_cell
from lookaround_cli.mapping.occupancy import OccupancyConfig, OccupancyGrid
from lookaround_cli.sim.navigation import NavGrid

ORIGIN = np.array([-1.0, 2.0])
PTS = np.array([[-1.0, 2.0], [-1.01, 2.49], [0.0, 3.0], [-0.76, 1.99], [10.2, 2.25]])
#: the cells of PTS with 0.5 m cells from ORIGIN: a cell holds its lower edges, not its upper ones
IY = np.array([0, 0, 2, -1, 0])
IX = np.array([0, -1, 2, 0, 22])


def test_world_to_cell_and_back() -> None:
    iy, ix = world_to_cell(PTS, ORIGIN, 0.5)
    assert iy.dtype == np.int64 and ix.dtype == np.int64
    np.testing.assert_array_equal(iy, IY)
    np.testing.assert_array_equal(ix, IX)
    centres = cell_to_world(IY, IX, ORIGIN, 0.5)
    np.testing.assert_allclose(centres[2], [0.25, 3.25])
    np.testing.assert_allclose(centres[1], [-1.25, 2.25])
    back = world_to_cell(centres, ORIGIN, 0.5)
    np.testing.assert_array_equal(back[0], IY)
    np.testing.assert_array_equal(back[1], IX)
    one = world_to_cell(np.array([0.0, 3.0]), ORIGIN, 0.5)  # a single (2,) point
    assert (int(one[0][0]), int(one[1][0])) == (2, 2)


def test_both_grids_index_alike() -> None:
    nav = NavGrid(origin=ORIGIN.copy(), cell_m=0.5, traversable=np.ones((4, 4), bool))
    occ = OccupancyGrid(OccupancyConfig(cell_m=0.5), origin=(-1.0, 2.0))
    for grid in (nav, occ):
        iy, ix = grid.world_to_cell(PTS)
        np.testing.assert_array_equal(iy, IY)
        np.testing.assert_array_equal(ix, IX)
        np.testing.assert_allclose(grid.cell_to_world(IY, IX), cell_to_world(IY, IX, ORIGIN, 0.5))
