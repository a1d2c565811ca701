"""The comparison grid's layout without a render: image size, cell boxes, the camera that
frames them, where figures, floors, contact bars and texts go, and how figures are placed."""
import itertools

import numpy as np
import pytest

from helpers import installed

grid_layout = installed("core.grid_layout")
skeleton = installed("core.skeleton")
J = {n: i for i, n in enumerate(skeleton.CANONICAL_JOINTS)}
SHAPES = [(1, 1), (1, 6), (2, 9), (5, 4), (3, 25)]


def standing_pose(facing_y=True):
    """(J, 3) Z-up figure 1.65 tall, toes on z = 0, facing +Y (its left at -X), or +X."""
    centre = {"hips": 1.0, "spine": 1.1, "chest": 1.3, "neck": 1.5, "head": 1.65}
    limbs = {"shoulder": (0.2, 1.45), "elbow": (0.22, 1.2), "wrist": (0.24, 1.0),
             "hip": (0.1, 0.95), "knee": (0.1, 0.5), "ankle": (0.1, 0.08), "toe": (0.1, 0.0)}
    pose = np.zeros((len(J), 3))
    for name, z in centre.items():
        pose[J[name]] = (0.0, 0.0, z)
    for name, (x, z) in limbs.items():
        pose[J[name + "_l"]] = (-x, 0.12 if name == "toe" else 0.0, z)
        pose[J[name + "_r"]] = (x, 0.12 if name == "toe" else 0.0, z)
    if not facing_y:                                   # turn -90 degrees: +Y to +X
        pose = pose[:, [1, 0, 2]] * (1, -1, 1)
    return pose


def project(layout, point):
    """Pixel (u, v), top-left origin, of world ``point`` through the layout's camera."""
    cam, (w, h) = layout.camera(), layout.size
    px = cam.ortho_scale / max(w, h)                   # Blender's ortho: scale spans the long side
    return ((point[0] - cam.location[0]) / px + w / 2, (cam.location[2] - point[2]) / px + h / 2)


@pytest.mark.parametrize("rows, cols", SHAPES)
def test_cell_boxes_tile_the_image(rows, cols):
    layout = grid_layout.GridLayout(rows, cols, height=1.7)
    w, h = layout.size
    r = layout.ratios
    assert (w, h) == (round(240 * (r.label_margin + cols * r.cell_width) / r.cell_height),
                      round(240 * (r.header_margin + rows * r.cell_height) / r.cell_height))
    boxes = layout.pixel_boxes()
    assert sorted(boxes) == list(itertools.product(range(rows), range(cols)))
    for (row, col), (x0, y0, x1, y1) in boxes.items():
        assert 0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h
        assert abs((y1 - y0) - 240) <= 1
        assert abs((x1 - x0) - 240 * r.cell_width / r.cell_height) <= 1
        if col:
            assert abs(x0 - boxes[(row, col - 1)][2]) <= 1       # columns touch
        if row:
            assert abs(y0 - boxes[(row - 1, col)][3]) <= 1       # rows touch
    # the margins hold the labels (left) and the frame numbers (top); the cells fill the rest
    assert abs(boxes[(0, 0)][0] - 240 * r.label_margin / r.cell_height) <= 1
    assert abs(boxes[(0, 0)][1] - 240 * r.header_margin / r.cell_height) <= 1
    assert w - boxes[(0, cols - 1)][2] <= 1 and h - boxes[(rows - 1, 0)][3] <= 1


@pytest.mark.parametrize("rows, cols", SHAPES)
def test_camera_sees_every_cell_where_its_box_says(rows, cols):
    layout = grid_layout.GridLayout(rows, cols, height=170.0)   # a centimetre rig
    cam, boxes = layout.camera(), layout.pixel_boxes()
    width, height = layout.extent
    assert cam.ortho_scale == pytest.approx(max(width, height))
    assert cam.ortho_scale / max(layout.size) == pytest.approx(layout.units_per_px, rel=2e-3)
    lift = layout.ratios.floor_lift / layout.ratios.cell_height * 240
    for (row, col), (x0, y0, x1, y1) in boxes.items():
        origin = layout.cell_origins(row)[col]
        u, v = project(layout, origin)
        assert u == pytest.approx((x0 + x1) / 2, abs=1.5)      # the hips above the centre
        assert v == pytest.approx(y1 - lift, abs=1.5)          # the floor near the bottom
        top = project(layout, origin + (0.0, 0.0, layout.height))[1]
        assert y0 < top < v                                    # a whole figure fits
    # the camera looks along +Y from in front of the texts, and clips none of it
    assert cam.location[1] < layout.row_label(0).location[1] < 0.0
    assert cam.clip_start < -cam.location[1] - 0.5 * layout.height
    assert cam.clip_end > -cam.location[1] + 0.5 * layout.height


@pytest.mark.parametrize("rows, cols", SHAPES)
def test_texts_sit_in_the_margins_and_under_the_floors(rows, cols):
    layout = grid_layout.GridLayout(rows, cols, height=1.0)
    boxes = layout.pixel_boxes()
    first_x = boxes[(0, 0)][0]
    for row in range(rows):
        label = layout.row_label(row)
        u, v = project(layout, label.location)
        assert label.align == 'RIGHT' and 0 < u < first_x
        assert boxes[(row, 0)][1] < v < boxes[(row, 0)][3]
        for col in range(cols):
            x0, y0, x1, y1 = boxes[(row, col)]
            u, v = project(layout, layout.error_note(row, col).location)
            assert x0 < u < x1 and project(layout, layout.cell_origins(row)[col])[1] < v < y1
    for col in range(cols):
        spot = layout.frame_header(col)
        u, v = project(layout, spot.location)
        assert spot.align == 'CENTER' and boxes[(0, col)][0] < u < boxes[(0, col)][2]
        assert 0 < v < boxes[(0, col)][1]
    u, v = project(layout, layout.legend().location)
    assert 0 < u < first_x and 0 < v < boxes[(0, 0)][1]
    assert layout.row_label(0).size > layout.frame_header(0).size > layout.legend().size


def test_floor_lines_and_contact_bars_lie_under_the_figures():
    layout = grid_layout.GridLayout(3, 5, height=1.6)
    for row in range(3):
        floor = layout.floor_z(row)
        line = layout.floor_line(row)
        origins = layout.cell_origins(row)
        np.testing.assert_allclose(origins[:, 2], floor)
        assert line.lo[0] < origins[0, 0] - 0.4 * layout.cell_width
        assert line.hi[0] > origins[-1, 0] + 0.4 * layout.cell_width
        assert line.lo[2] < line.hi[2] < floor
        assert line.lo[1] < 0.0 < line.hi[1]
        bar = layout.contact_bar(row, foot_x=origins[2, 0] + 0.1)
        assert (bar.lo[0] + bar.hi[0]) / 2 == pytest.approx(origins[2, 0] + 0.1)
        assert line.hi[2] < bar.hi[2] < floor and bar.lo[2] < bar.hi[2]
        assert bar.hi[0] - bar.lo[0] < layout.cell_width / 2
    assert layout.floor_z(0) > layout.floor_z(1) > layout.floor_z(2)
    assert layout.floor_z(0) - layout.floor_z(1) == pytest.approx(layout.cell_height)


def test_every_position_scales_with_the_figure_height():
    small, large = grid_layout.GridLayout(2, 3, 1.0), grid_layout.GridLayout(2, 3, 250.0)
    assert small.size == large.size
    assert small.pixel_boxes() == large.pixel_boxes()
    for get in (lambda g: g.camera().location, lambda g: g.row_label(1).location,
                lambda g: g.error_note(1, 2).location, lambda g: g.frame_header(2).location,
                lambda g: g.legend().location, lambda g: g.floor_line(1).lo,
                lambda g: g.contact_bar(1, 0.3 * g.height).hi, lambda g: g.cell_origins(1)):
        np.testing.assert_allclose(np.asarray(get(large)), 250.0 * np.asarray(get(small)),
                                   rtol=1e-12, atol=1e-9)
    assert large.bone_radius == pytest.approx(250.0 * small.bone_radius)


def test_proportions_and_cell_pixels_change_the_layout():
    base = grid_layout.GridLayout(2, 4, 1.7)
    half = grid_layout.GridLayout(2, 4, 1.7, cell_px=120)
    assert all(abs(a - b / 2) <= 1 for a, b in zip(half.size, base.size))
    wide = grid_layout.GridLayout(2, 4, 1.7, ratios=grid_layout.GridProportions(cell_width=1.8))
    x0, _, x1, _ = wide.pixel_boxes()[(0, 1)]
    assert abs((x1 - x0) - 2 * 240 * 0.9 / 1.3) <= 1
    assert wide.size[1] == base.size[1] and wide.size[0] > base.size[0]


def test_facing_rotation_turns_the_walk_to_the_right():
    poses = np.stack([standing_pose() + (0.0, 0.05 * k, 0.0) for k in range(4)])
    rot = grid_layout.facing_rotation(poses)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    np.testing.assert_allclose(rot @ (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), atol=1e-9)
    np.testing.assert_allclose(rot @ (0.0, 0.0, 1.0), (0.0, 0.0, 1.0))
    already = grid_layout.facing_rotation(standing_pose(facing_y=False)[None])
    np.testing.assert_allclose(already, np.eye(3), atol=1e-9)
    both_ways = np.stack((standing_pose(False), standing_pose(False) * (-1, -1, 1)))
    np.testing.assert_allclose(grid_layout.facing_rotation(both_ways), np.eye(3))  # no facing


def test_place_poses_puts_each_figure_on_its_cell():
    layout = grid_layout.GridLayout(2, 3, height=1.65)
    walk = np.stack([standing_pose() + (3.0, 0.4 * k, 0.2) for k in range(3)])   # floor 0.2
    rot = grid_layout.facing_rotation(walk)
    origins = layout.cell_origins(1)
    placed = grid_layout.place_poses(walk, walk, 0.2, rot, origins)
    np.testing.assert_allclose(placed[:, J["hips"]], origins + (0.0, 0.0, 1.0), atol=1e-12)
    np.testing.assert_allclose(placed[..., 2].min(axis=1), origins[:, 2], atol=1e-12)
    assert (placed[:, J["toe_r"], 0] > placed[:, J["ankle_r"], 0]).all()      # toes forward
    # a forecast is placed by the reference row's hips: its drift stays visible
    drifted = walk + (0.0, 0.1, 0.0)
    moved = grid_layout.place_poses(drifted, walk, 0.2, rot, origins)
    np.testing.assert_allclose(moved - placed, np.broadcast_to((0.1, 0.0, 0.0), placed.shape),
                               atol=1e-12)
