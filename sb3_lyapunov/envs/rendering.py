"""A minimal numpy raster canvas for the ``rgb_array`` render mode of the non-MuJoCo environments.

SB3 builds an environment given by its id with ``gym.make(env_id, render_mode="rgb_array")``, so every
environment of this package must accept that mode; the MuJoCo ones get it from gymnasium's
``MujocoEnv``, the pure-Python ones draw simple frames with this canvas (no pygame dependency).
"""

from __future__ import annotations

import numpy as np

Color = tuple[int, int, int]


class Canvas:
    """
    An RGB image in world coordinates: ``x`` to the right, ``y`` up.

    :param width: Image width in pixels.
    :param height: Image height in pixels.
    :param x_range: World ``x`` shown from left to right edge.
    :param y_range: World ``y`` shown from bottom to top edge.
    :param background: Background colour.
    """

    def __init__(
        self,
        width: int,
        height: int,
        x_range: tuple[float, float],
        y_range: tuple[float, float],
        background: Color = (255, 255, 255),
    ) -> None:
        self.image = np.empty((height, width, 3), dtype=np.uint8)
        self.image[:] = background
        self._cols = np.linspace(x_range[0], x_range[1], width)[None, :]
        self._rows = np.linspace(y_range[1], y_range[0], height)[:, None]

    def rectangle(self, x0: float, y0: float, x1: float, y1: float, color: Color) -> None:
        """
        Fill the axis-aligned rectangle ``[x0, x1] x [y0, y1]``.

        :param x0: One corner's ``x``.
        :param y0: One corner's ``y``.
        :param x1: The opposite corner's ``x``.
        :param y1: The opposite corner's ``y``.
        :param color: Fill colour.
        """
        inside = (
            (self._cols >= min(x0, x1))
            & (self._cols <= max(x0, x1))
            & (self._rows >= min(y0, y1))
            & (self._rows <= max(y0, y1))
        )
        self.image[inside] = color

    def disc(self, x: float, y: float, radius: float, color: Color) -> None:
        """
        Fill a disc.

        :param x: Centre ``x``.
        :param y: Centre ``y``.
        :param radius: Radius in world units.
        :param color: Fill colour.
        """
        self.image[(self._cols - x) ** 2 + (self._rows - y) ** 2 <= radius**2] = color

    def segment(self, x0: float, y0: float, x1: float, y1: float, width: float, color: Color) -> None:
        """
        Draw a thick segment from ``(x0, y0)`` to ``(x1, y1)``.

        :param x0: Start ``x``.
        :param y0: Start ``y``.
        :param x1: End ``x``.
        :param y1: End ``y``.
        :param width: Thickness in world units.
        :param color: Line colour.
        """
        dx, dy = x1 - x0, y1 - y0
        length_sq = max(dx * dx + dy * dy, 1e-12)
        t = np.clip(((self._cols - x0) * dx + (self._rows - y0) * dy) / length_sq, 0.0, 1.0)
        dist_sq = (self._cols - x0 - t * dx) ** 2 + (self._rows - y0 - t * dy) ** 2
        self.image[dist_sq <= (width / 2.0) ** 2] = color
