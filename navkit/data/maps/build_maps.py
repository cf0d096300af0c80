"""Draw the shipped building maps (``python navkit/data/maps/build_maps.py``).

Each map is a grid of 0.05 m cells written as a ``map_server`` YAML file and a PNG image
(254 free, 0 occupied, 205 unknown, as ROS ``map_saver`` writes them). The drawing is plain
rectangles in metres, so the maps are easy to read and to edit here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from PIL import Image

RES = 0.05
HERE = Path(__file__).parent
FREE, OCC, UNK = 254, 0, 205


class Canvas:
    def __init__(self, width: float, height: float, margin: float = 0.5) -> None:
        self.nx = round((width + 2 * margin) / RES)
        self.ny = round((height + 2 * margin) / RES)
        self.m = margin
        self.img = np.full((self.nx, self.ny), UNK, dtype=np.uint8)  # [i (x), j (y)]

    def box(self, x0: float, y0: float, x1: float, y1: float, value: int) -> None:
        """Fill the rectangle [x0, x1] x [y0, y1] [m] (building coordinates)."""
        i0, i1 = round((x0 + self.m) / RES), round((x1 + self.m) / RES)
        j0, j1 = round((y0 + self.m) / RES), round((y1 + self.m) / RES)
        self.img[i0:i1, j0:j1] = value

    def save(self, name: str) -> None:
        Image.fromarray(np.ascontiguousarray(self.img.T[::-1])).save(HERE / f"{name}.png")
        meta = {
            "image": f"{name}.png",
            "resolution": RES,
            "origin": [-self.m, -self.m, 0.0],
            "negate": 0,
            "occupied_thresh": 0.65,
            "free_thresh": 0.196,
        }
        (HERE / f"{name}.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))


def walls(c: Canvas, w: float, h: float, t: float = 0.2) -> None:
    c.box(0, 0, w, h, OCC)
    c.box(t, t, w - t, h - t, FREE)


def office() -> None:
    """24 m x 16 m: a corridor (y 7-9 m) between two rows of four rooms, 1 m doors, desks."""
    w, h = 24.0, 16.0
    c = Canvas(w, h)
    walls(c, w, h)
    for y0, y1 in ((6.9, 7.1), (8.9, 9.1)):  # corridor walls
        c.box(0, y0, w, y1, OCC)
    for x in (6.0, 12.0, 18.0):  # room partitions
        c.box(x - 0.1, 0, x + 0.1, 7.0, OCC)
        c.box(x - 0.1, 9.0, x + 0.1, h, OCC)
    for k in range(4):  # doors into the corridor, and desks
        cx = 6.0 * k + 3.0
        c.box(cx - 0.5, 6.85, cx + 0.5, 7.15, FREE)
        c.box(
            cx - 0.5 + (1.0 if k % 2 else -1.0),
            8.85,
            cx + 0.5 + (1.0 if k % 2 else -1.0),
            9.15,
            FREE,
        )
        c.box(cx - 1.5, 2.0, cx - 0.3, 3.0, OCC)
        c.box(cx + 0.6, 3.8, cx + 1.8, 4.6, OCC)
        c.box(cx - 1.2, 12.0, cx + 0.2, 12.8, OCC)
        c.box(cx + 0.9, 13.6, cx + 1.7, 14.8, OCC)
    c.box(w - 0.2, 7.3, w, 8.7, OCC)  # corridor end (closed)
    c.save("office")


def warehouse() -> None:
    """30 m x 20 m: eight racks (1 m deep) with 1.6 m aisles, a cross aisle and a dock area."""
    w, h = 30.0, 20.0
    c = Canvas(w, h)
    walls(c, w, h)
    for k in range(8):
        x0 = 4.0 + k * 2.6
        c.box(x0, 2.5, x0 + 1.0, 9.0, OCC)
        c.box(x0, 11.0, x0 + 1.0, 17.5, OCC)
    for x, y in ((26.5, 4.0), (27.5, 8.0), (26.0, 13.0), (27.8, 16.5)):  # pallets on the dock
        c.box(x - 0.6, y - 0.6, x + 0.6, y + 0.6, OCC)
    c.save("warehouse")


def hall() -> None:
    """20 m x 20 m: a hall with a 4 x 4 grid of 0.6 m pillars, two screens and an entrance."""
    w, h = 20.0, 20.0
    c = Canvas(w, h)
    walls(c, w, h)
    for i in range(4):
        for j in range(4):
            x, y = 3.5 + 4.3 * i, 3.5 + 4.3 * j
            c.box(x - 0.3, y - 0.3, x + 0.3, y + 0.3, OCC)
    c.box(6.0, 9.6, 9.5, 9.8, OCC)  # screens
    c.box(12.5, 14.0, 12.7, 17.5, OCC)
    c.save("hall")


if __name__ == "__main__":
    office()
    warehouse()
    hall()
