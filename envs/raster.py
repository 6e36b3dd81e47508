"""Numpy-only rasterization of one particle world (no pygame): arena, goals, agents as discs."""

from __future__ import annotations

import numpy as np

FRAME_SIZE = 300
# View a little beyond the arena: nothing stops agents from leaving it (no walls in Table A2).
VIEW_MARGIN = 1.2
# Real sizes are a few pixels at 300 px (diameter 0.05 of a 2.4 wide view); keep them visible.
MIN_AGENT_RADIUS_PX = 4.0
MIN_GOAL_RADIUS_PX = 3.0
BACKGROUND = np.array([255, 255, 255], dtype=np.uint8)
ARENA = np.array([242, 242, 242], dtype=np.uint8)
GOAL_OPEN = np.array([200, 60, 60], dtype=np.uint8)  # red: not visited / not covered
GOAL_DONE = np.array([60, 170, 80], dtype=np.uint8)  # green: visited / covered
AGENT_COLOURS = np.array(
    [[31, 119, 180], [255, 127, 14], [148, 103, 189], [23, 190, 207], [140, 86, 75], [227, 119, 194],
     [127, 127, 127], [188, 189, 34], [44, 160, 44], [214, 39, 40]],
    dtype=np.uint8,
)  # fmt: skip


def _disc(img: np.ndarray, cx: float, cy: float, r: float, colour: np.ndarray) -> None:
    """Paint a filled disc of radius ``r`` pixels centred at pixel (cx, cy), clipped to the image."""
    h, w = img.shape[:2]
    x0, x1 = max(int(np.floor(cx - r)), 0), min(int(np.ceil(cx + r)) + 1, w)
    y0, y1 = max(int(np.floor(cy - r)), 0), min(int(np.ceil(cy + r)) + 1, h)
    if x0 >= x1 or y0 >= y1:
        return
    ys, xs = np.ogrid[y0:y1, x0:x1]
    mask = (xs - cx) ** 2 + (ys - cy) ** 2 <= r * r
    img[y0:y1, x0:x1][mask] = colour


def draw_frame(
    positions: np.ndarray,
    goals: np.ndarray,
    visited: np.ndarray,
    *,
    arena_size: float = 1.0,
    agent_diameter: float = 0.05,
    goal_radius: float = 0.02,
    size: int = FRAME_SIZE,
) -> np.ndarray:
    """One RGB frame (size, size, 3) uint8 of a world: agents (N, 2), goals (K, 2), visited flags (K,).

    World y points up in the image. Goals turn from red to green when visited (covered).
    """
    img = np.empty((size, size, 3), dtype=np.uint8)
    img[:] = BACKGROUND
    half_view = VIEW_MARGIN * arena_size
    scale = size / (2.0 * half_view)

    def to_px(p: np.ndarray) -> tuple[float, float]:
        return (p[0] + half_view) * scale, (half_view - p[1]) * scale

    lo, hi = round((half_view - arena_size) * scale), round((half_view + arena_size) * scale)
    img[lo:hi, lo:hi] = ARENA
    r_goal = max(goal_radius * scale, MIN_GOAL_RADIUS_PX)
    for g, done in zip(np.asarray(goals), np.asarray(visited)):
        _disc(img, *to_px(g), r_goal, GOAL_DONE if done else GOAL_OPEN)
    r_agent = max(0.5 * agent_diameter * scale, MIN_AGENT_RADIUS_PX)
    for i, p in enumerate(np.asarray(positions)):
        _disc(img, *to_px(p), r_agent, AGENT_COLOURS[i % len(AGENT_COLOURS)])
    return img
