"""Where everything of a comparison grid goes: cells, floors, contact bars, labels, camera.

A grid shows ``rows`` x ``cols`` cells of stick figures, all in one world-space plane
(X to the right, Z up) seen by one orthographic camera looking along +Y, so every cell has
the same scale. Every length is a ratio of ``height``, the figures' median standing height
(:class:`GridProportions` names each ratio), so a grid of centimetre rigs and one of metre
rigs look the same; the image is ``cell_px`` pixels per cell height. Cell ``(r, c)`` has its
figure's hips above x = ``c`` cell widths and its floor at the bottom of row ``r`` (row 0 on
top, just below the frame numbers); the row labels sit in a left margin. Pixel boxes have
their origin at the image's top left. Pure numpy: the Blender layer only turns these
positions into objects.
"""
from dataclasses import dataclass, field
from typing import Dict, Tuple

import numpy as np

from .features import heading_rotation, world_to_yup_mm
from .skeleton import CANONICAL_JOINTS

CELL_PX = 240                            # default pixel height of one cell
Vec3 = Tuple[float, float, float]
PixelBox = Tuple[int, int, int, int]
_HIPS = CANONICAL_JOINTS.index("hips")


@dataclass(frozen=True)
class GridProportions:
    """Every ratio of a grid's layout, in figure heights unless the name says otherwise."""
    cell_width: float = 0.9              # one column
    cell_height: float = 1.3             # one row
    label_margin: float = 1.0            # left of the first column, for the row labels
    header_margin: float = 0.35          # above the first row, for the frame numbers
    floor_lift: float = 0.12             # a row's floor above the bottom of its cells
    bone_radius: float = 0.012           # stick-figure tubes
    text_depth: float = 0.5              # texts this far in front of the figures (toward -Y)
    label_gap: float = 0.05              # right edge of the row labels to the first cell
    label_size: float = 0.13
    header_size: float = 0.1
    legend_size: float = 0.07
    error_size: float = 0.07
    error_drop: float = 0.075            # MPJPE note's centre below the floor
    floor_half_width: float = 0.45       # floor line beyond the outer figures, in cell widths
    floor_half_depth: float = 0.3
    floor_top: float = 0.02              # floor line's top below the floor
    floor_bottom: float = 0.03
    contact_half_length: float = 0.07    # contact bar: half its length and depth
    contact_top: float = 0.005           # contact bar's top below the floor
    contact_bottom: float = 0.025
    camera_distance: float = 20.0        # in front of the figures (-Y)
    clip_start: float = 0.01
    clip_end: float = 100.0


@dataclass(frozen=True)
class TextSpot:
    """Where a text goes: ``location`` of its anchor, ``size`` (world units) and ``align``
    ('CENTER' or 'RIGHT': the anchor is the text's centre or its right end)."""
    location: Vec3
    size: float
    align: str = 'CENTER'


@dataclass(frozen=True)
class Box:
    """An axis-aligned box from corner ``lo`` to corner ``hi`` (world units)."""
    lo: Vec3
    hi: Vec3


@dataclass(frozen=True)
class CameraFrame:
    """The orthographic camera looking along +Y that sees exactly the whole grid."""
    location: Vec3
    ortho_scale: float
    clip_start: float
    clip_end: float


@dataclass(frozen=True)
class GridLayout:
    """The layout of ``rows`` x ``cols`` cells of figures ``height`` tall (world units)."""
    rows: int
    cols: int
    height: float
    cell_px: int = CELL_PX
    ratios: GridProportions = field(default_factory=GridProportions)

    def _h(self, ratio: float) -> float:
        return ratio * self.height

    @property
    def cell_width(self) -> float:
        """World width of one cell."""
        return self._h(self.ratios.cell_width)

    @property
    def cell_height(self) -> float:
        """World height of one cell."""
        return self._h(self.ratios.cell_height)

    @property
    def bone_radius(self) -> float:
        """Tube radius of the stick figures."""
        return self._h(self.ratios.bone_radius)

    @property
    def units_per_px(self) -> float:
        """World units per image pixel."""
        return self.cell_height / self.cell_px

    @property
    def extent(self) -> Tuple[float, float]:
        """World (width, height) of the whole image."""
        return (self._h(self.ratios.label_margin) + self.cols * self.cell_width,
                self._h(self.ratios.header_margin) + self.rows * self.cell_height)

    @property
    def corner(self) -> Tuple[float, float]:
        """World (x, z) of the image's top left corner."""
        return -0.5 * self.cell_width - self._h(self.ratios.label_margin), \
            self._h(self.ratios.header_margin)

    @property
    def size(self) -> Tuple[int, int]:
        """Image (width, height) in pixels."""
        width, height = self.extent
        return int(round(width / self.units_per_px)), int(round(height / self.units_per_px))

    def column_x(self, col: int) -> float:
        """World x of column ``col``'s centre (its figures' hips)."""
        return col * self.cell_width

    def floor_z(self, row: int) -> float:
        """World z of row ``row``'s floor."""
        return -(row + 1) * self.cell_height + self._h(self.ratios.floor_lift)

    def cell_origins(self, row: int) -> np.ndarray:
        """(cols, 3) world points under the hips of row ``row``'s figures, on its floor."""
        x = np.arange(self.cols) * self.cell_width
        return np.column_stack((x, np.zeros(self.cols), np.full(self.cols, self.floor_z(row))))

    def floor_line(self, row: int) -> Box:
        """The floor line under the figures of row ``row``."""
        r, z = self.ratios, self.floor_z(row)
        half = r.floor_half_width * self.cell_width
        return Box((-half, -self._h(r.floor_half_depth), z - self._h(r.floor_bottom)),
                   ((self.cols - 1) * self.cell_width + half, self._h(r.floor_half_depth),
                    z - self._h(r.floor_top)))

    def contact_bar(self, row: int, foot_x: float) -> Box:
        """The bar that flags a right-foot contact under a foot at world x ``foot_x``."""
        r, z = self.ratios, self.floor_z(row)
        half = self._h(r.contact_half_length)
        return Box((foot_x - half, -half, z - self._h(r.contact_bottom)),
                   (foot_x + half, half, z - self._h(r.contact_top)))

    def _left_of_cells(self) -> float:
        return -0.5 * self.cell_width - self._h(self.ratios.label_gap)

    def _header_z(self) -> float:
        return 0.5 * self._h(self.ratios.header_margin)

    def row_label(self, row: int) -> TextSpot:
        """The row's name, right-aligned in the left margin, half a figure above its floor."""
        return TextSpot((self._left_of_cells(), -self._h(self.ratios.text_depth),
                         self.floor_z(row) + 0.5 * self.height),
                        self._h(self.ratios.label_size), 'RIGHT')

    def error_note(self, row: int, col: int) -> TextSpot:
        """The cell's error note, under its floor."""
        return TextSpot((self.column_x(col), -self._h(self.ratios.text_depth),
                         self.floor_z(row) - self._h(self.ratios.error_drop)),
                        self._h(self.ratios.error_size))

    def frame_header(self, col: int) -> TextSpot:
        """The column's frame number, in the top margin."""
        return TextSpot((self.column_x(col), -self._h(self.ratios.text_depth), self._header_z()),
                        self._h(self.ratios.header_size))

    def legend(self) -> TextSpot:
        """The legend of the contact bars, in the top left corner."""
        return TextSpot((self._left_of_cells(), -self._h(self.ratios.text_depth),
                         self._header_z()), self._h(self.ratios.legend_size), 'RIGHT')

    def camera(self) -> CameraFrame:
        """The camera that frames the image exactly (its larger side is ``ortho_scale``)."""
        (width, height), (x_min, z_max) = self.extent, self.corner
        return CameraFrame((x_min + width / 2, -self._h(self.ratios.camera_distance),
                            z_max - height / 2), max(width, height),
                           self._h(self.ratios.clip_start), self._h(self.ratios.clip_end))

    def pixel_boxes(self) -> Dict[Tuple[int, int], PixelBox]:
        """{(row, col): (x0, y0, x1, y1)} pixel box of every cell, origin at the top left."""
        x_min, z_max = self.corner
        upp = self.units_per_px
        boxes = {}
        for r in range(self.rows):
            for c in range(self.cols):
                x0 = (c * self.cell_width - 0.5 * self.cell_width - x_min) / upp
                y0 = (z_max - (-r * self.cell_height)) / upp
                boxes[(r, c)] = (int(x0), int(y0), int(x0 + self.cell_width / upp),
                                 int(y0 + self.cell_height / upp))
        return boxes


def facing_rotation(poses: np.ndarray) -> np.ndarray:
    """(3, 3) rotation about +Z that turns the mean horizontal facing of world Z-up poses
    (N, J, 3) to +X (the figures walk to the right)."""
    r = heading_rotation(world_to_yup_mm(poses, 2, 1.0))          # maps heading to +Z (Y up)
    fwd = np.stack((r[:, 2, 0], -r[:, 2, 2]), axis=-1).mean(axis=0)
    n = np.linalg.norm(fwd)
    fx, fy = fwd / n if n > 1e-9 else (1.0, 0.0)
    yaw = -np.arctan2(fy, fx)
    return np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])


def place_poses(poses: np.ndarray, anchors: np.ndarray, floor: float, rotation: np.ndarray,
                origins: np.ndarray) -> np.ndarray:
    """World poses (C, J, 3) moved into their cells: each column's point above the ``floor``
    height under the hips of ``anchors`` (C, J, 3) goes to its cell origin (C, 3) (see
    :meth:`GridLayout.cell_origins`), the pose turned by ``rotation`` about it."""
    hips = np.asarray(anchors, dtype=np.float64)[:, _HIPS]
    centre = np.column_stack((hips[:, 0], hips[:, 1], np.full(len(hips), float(floor))))
    moved = np.asarray(poses, dtype=np.float64) - centre[:, None]
    return moved @ np.asarray(rotation).T + np.asarray(origins)[:, None]
