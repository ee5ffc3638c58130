"""Patroller reward features ``phi[pose, action, k]``, compiled from the config.

Binary features of (pose, intended action), read off the motion table (paper Sec. 5):

* ``moved``: the action, if it happens, leaves the current cell;
* ``turn_around@ZONE``: the action is TURN_AROUND and the cell lies in ZONE
  (``other``: in no named zone);
* ``enter_room`` / ``leave_room``: the action moves from a non-room cell into a room
  cell / from a room cell out of the rooms;
* ``in_room``: the current cell is room floor.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from mirl_env.config import OTHER_ZONE
from mirl_env.constants import ROOM, Action
from mirl_env.maps import GridMap
from mirl_env.model import Motion

__all__ = ["feature_table", "zone_masks"]


def zone_masks(
    grid_map: GridMap, motion: Motion, zones: Mapping[str, Sequence[Sequence[int]]]
) -> dict[str, np.ndarray]:
    """``{name: in_zone[cell]}`` bool arrays of shape (C,) over the robot's cells, plus ``other``.

    Raises ValueError (naming the zone and entry) for cells off the map or off the robot's cells.
    """
    masks: dict[str, np.ndarray] = {}
    for name, entries in zones.items():
        m = np.zeros(motion.n_cells, dtype=bool)
        for i, e in enumerate(entries):
            r0, c0, r1, c1 = (e[0], e[1], e[0], e[1]) if len(e) == 2 else tuple(e)
            if not (0 <= r0 <= r1 < grid_map.height and 0 <= c0 <= c1 < grid_map.width):
                raise ValueError(
                    f"zones.{name}[{i}] = {list(e)} is not inside the {grid_map.height}x{grid_map.width} map"
                )
            ids = motion.cell_index[r0 : r1 + 1, c0 : c1 + 1].ravel()
            if (ids < 0).all():
                raise ValueError(f"zones.{name}[{i}] = {list(e)} covers no cell a patroller may stand on")
            m[ids[ids >= 0]] = True
        masks[name] = m
    masks[OTHER_ZONE] = ~np.any(list(masks.values()), axis=0) if masks else np.ones(motion.n_cells, dtype=bool)
    return masks


def feature_table(
    grid_map: GridMap, motion: Motion, names: Sequence[str], zones: Mapping[str, Sequence[Sequence[int]]]
) -> npt.NDArray[np.float64]:
    """``phi[pose, action, k]`` of shape (P, A, K) for the features ``names``."""
    masks = zone_masks(grid_map, motion, zones)
    cell = motion.pose_cell  # (P,)
    next_cell = motion.next_pose // 4  # (P, A)
    is_room = grid_map.chars[motion.cells[:, 0], motion.cells[:, 1]] == ROOM  # (C,)
    P, A = motion.next_pose.shape
    phi = np.zeros((P, A, len(names)), dtype=np.float64)
    for k, name in enumerate(names):
        kind, _, zone = name.partition("@")
        if kind == "moved":
            phi[:, :, k] = next_cell != cell[:, None]
        elif kind == "turn_around":
            phi[:, Action.TURN_AROUND, k] = masks[zone][cell]
        elif kind == "in_room":
            phi[:, :, k] = is_room[cell][:, None]
        elif kind == "enter_room":
            phi[:, :, k] = ~is_room[cell][:, None] & is_room[next_cell]
        elif kind == "leave_room":
            phi[:, :, k] = is_room[cell][:, None] & ~is_room[next_cell]
        else:
            raise ValueError(f"unknown feature {name!r}")
    return phi
