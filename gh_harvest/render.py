"""Pictures of a greenhouse: the whole field as in the paper's Fig. 2, or a text map."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from gh_harvest.world import World

YELLOW = np.array((255, 215, 0), dtype=np.uint8)
GRID_LINE = np.array((60, 60, 60), dtype=np.uint8)
ROBOT_CHAR, ROBOT_FULL_CHAR = "R", "r"


def render_rgb(world: World, i: int, cell: int = 24) -> np.ndarray:
    """The field of greenhouse ``i`` as an RGB image: cells in the observation's colours, the robot's
    observed window outlined in yellow, the robot as a disc in its observed colour (blue, black at full load)."""
    height, width = world.height, world.width
    image = np.repeat(np.repeat(world.field_colours(i), cell, axis=0), cell, axis=1)
    image[::cell, :] = GRID_LINE
    image[:, ::cell] = GRID_LINE
    row, col = world.to_row_col(world.position[i])

    yy, xx = np.mgrid[0:cell, 0:cell]
    disc = (yy - cell / 2 + 0.5) ** 2 + (xx - cell / 2 + 0.5) ** 2 <= (cell * 0.38) ** 2
    flat = world.env_starts[i : i + 1] + world.position[i : i + 1]
    robot = image[row * cell : (row + 1) * cell, col * cell : (col + 1) * cell]
    robot[disc] = world.robot_colours(flat, world.load[i : i + 1])[0]

    radius, thickness = world.pad, max(2, cell // 10)
    top, left = max(0, (row - radius) * cell), max(0, (col - radius) * cell)
    bottom, right = min(height * cell, (row + radius + 1) * cell), min(width * cell, (col + radius + 1) * cell)
    image[top : top + thickness, left:right] = YELLOW
    image[bottom - thickness : bottom, left:right] = YELLOW
    image[top:bottom, left : left + thickness] = YELLOW
    image[top:bottom, right - thickness : right] = YELLOW
    return image


def render_ansi(world: World, i: int) -> str:
    """The text map of greenhouse ``i`` (``Layout.to_string`` characters) with the robot as ``R``
    (``r`` at full load); a last line gives the step, the load and the fruits collected."""
    chars = np.array([list(row) for row in world.layout(i).to_string().splitlines()])
    full = world.load[i] >= world.config.capacity
    chars[world.to_row_col(world.position[i])] = ROBOT_FULL_CHAR if full else ROBOT_CHAR
    status = (
        f"step {world.steps[i]}  load {world.load[i]}/{world.config.capacity}  "
        f"collected {world.fruits_collected[i]}/{world.fruits_total[i]}"
    )
    return "\n".join("".join(r) for r in chars) + "\n" + status + "\n"
