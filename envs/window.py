"""The window of ``render_mode="human"``: frames shown with pygame, as MPE2 shows its own.

pygame is an optional extra (``pip install "sb3-br[render]"``, which installs ``pygame-ce``, the
pygame that MPE2 uses); nothing imports it until a human-mode env draws its first frame. On a
machine without a screen, ``SDL_VIDEODRIVER=dummy`` gives a window that is never seen (the
tests run that way).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np


def _pygame() -> Any:
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # no greeting on stdout
    try:
        import pygame
    except ImportError as exc:
        raise ImportError(
            'render_mode="human" needs pygame: pip install "sb3-br[render]" (or pip install pygame-ce)'
        ) from exc
    return pygame


class Window:
    """A pygame window showing RGB frames at (at most) ``fps`` frames per second.

    The window opens with the first frame, takes that frame's size, and keeps responding to the
    desktop (its events are pumped with every frame); :meth:`close` shuts it.
    """

    def __init__(self, title: str = "sb3-br", fps: float = 25.0) -> None:
        self.title = title
        self.fps = fps
        self._screen: Any = None
        self._clock: Any = None

    @property
    def is_open(self) -> bool:
        """Whether the window is open (after a frame, before :meth:`close`)."""
        return self._screen is not None

    def show(self, frame: np.ndarray) -> None:
        """Draw ``frame`` (H, W, 3) uint8, then wait as long as ``fps`` asks."""
        pygame = _pygame()
        frame = np.asarray(frame, dtype=np.uint8)
        if self._screen is None:
            pygame.display.init()
            self._screen = pygame.display.set_mode((frame.shape[1], frame.shape[0]))
            pygame.display.set_caption(self.title)
            self._clock = pygame.time.Clock()
        pygame.event.pump()
        pygame.surfarray.blit_array(self._screen, frame.swapaxes(0, 1))  # pygame is (x, y), numpy (row, col)
        pygame.display.flip()
        self._clock.tick(self.fps)

    def pixels(self) -> np.ndarray:
        """What the window shows now, (H, W, 3) uint8 (a copy): for tests."""
        if self._screen is None:
            raise RuntimeError("the window is not open")
        return np.asarray(_pygame().surfarray.array3d(self._screen)).swapaxes(0, 1).copy()

    def close(self) -> None:
        """Close the window (nothing happens when it is not open)."""
        if self._screen is not None:
            _pygame().display.quit()
            self._screen = None
            self._clock = None
