"""Comparison grids: stick figures of several motions (rows) at several frames (columns),
rendered headless with Workbench into one PNG.

Rows: ``original`` (the action), ``retimed`` (the action re-timed to its median cycle, as in
the paper's Figure 2), ``ground_truth`` (the action, as the reference of predictions),
``histrep`` and ``deftnet`` (each model's 1-second forecast from the history that ends at
``start``). Every cell is laid out in one temporary scene and seen by one orthographic
side-view camera, so every cell has exactly the same scale and view; row labels and frame
numbers are text objects, each row has a floor line, a red marker under the right foot
flags the cell nearest to each right-foot contact, and each forecast cell shows its MPJPE
against the action. Everything temporary (scene, objects,
meshes, camera, world, render result) is removed afterwards, so the user's scene is left as
it was.
"""
import os
import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from ..core import output_files, preview
from ..core import retime as core_retime
from ..core.errors import DeftNetError
from ..core.features import canonical_positions, heading_rotation, world_to_yup_mm
from ..core.motion import transform_points
from ..core.skeleton import CANONICAL_JOINTS, CANONICAL_PARENTS
from . import anim_io, ghosts, markers, pipeline

ROWS = ("original", "retimed", "ground_truth", "histrep", "deftnet")
PREDICTED = ("histrep", "deftnet")
LABELS = {"original": "Original", "retimed": "Re-timed", "ground_truth": "Ground truth",
          "histrep": "HistRep", "deftnet": "DeFT-Net"}
COLORS = {"original": (0.25, 0.25, 0.3), "retimed": (0.55, 0.2, 0.75),
          "ground_truth": preview.ROW_COLORS["ground_truth"],
          "histrep": preview.ROW_COLORS["histrep"], "deftnet": preview.ROW_COLORS["deftnet"]}
CONTACT_COLOR = (0.9, 0.05, 0.05)
CELL_PX = 240                       # pixel height of one cell
FUTURE_STEPS = (1, 5, 10, 15, 20, 25)
_J = {n: i for i, n in enumerate(CANONICAL_JOINTS)}
_FACES = preview.stick_topology(CANONICAL_PARENTS)[2]


class GridError(DeftNetError, ValueError):
    """A grid that cannot be rendered (bad rows or frames, history too short, bad path)."""


@dataclass
class GridResult:
    """path; rows; frames (column frames); size (width, height) px; cells: {(row, col):
    (x0, y0, x1, y1)} pixel boxes with the origin at the top left; seconds spent rendering."""
    path: str
    rows: list
    frames: list
    size: tuple
    cells: dict = field(default_factory=dict)
    seconds: float = 0.0
    start: int = None


def parse_rows(text):
    """Row names from ``"a,b"`` (or a list); raises GridError on unknown or empty rows."""
    items = [r.strip() for r in (text.split(",") if isinstance(text, str) else text) if r.strip()]
    if not items:
        raise GridError("no rows given; use e.g. original,retimed or ground_truth,histrep,deftnet")
    bad = [r for r in items if r not in ROWS]
    if bad:
        raise GridError(f"unknown row(s) {', '.join(bad)}; use {', '.join(ROWS)}")
    return items


def parse_frames(text):
    """Column frames from ``"10,20,30"`` / ``"10-40:5"`` (or a list); None when empty."""
    if text is None or (isinstance(text, str) and not text.strip()):
        return None
    if not isinstance(text, str):
        return [int(f) for f in text]
    out = []
    try:
        for part in text.replace(" ", "").split(","):
            if "-" in part[1:]:
                rng, _, step = part.partition(":")
                a, b = rng.split("-", 1) if not rng.startswith("-") else rng[1:].split("-", 1)
                out.extend(range(int(a), int(b) + 1, int(step or 1)))
            elif part:
                out.append(int(part))
    except ValueError:
        raise GridError(f"cannot read frames {text!r}; use e.g. 10,20,30 or 10-60:10") from None
    return out


def check_output(path):
    """Raise GridError unless a PNG can be written at ``path``."""
    if not path:
        raise GridError("no output path given")
    if not path.lower().endswith(".png"):
        raise GridError(f"the output must be a .png file: {path}")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise GridError(f"output folder does not exist: {folder}")
    if not os.access(folder, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise GridError(f"output path cannot be written: {path}")
    if os.path.isdir(path):
        raise GridError(f"output path is a folder: {path}")


# ---- the motions of the rows ----------------------------------------------------------------
def _world(obj, motion, mapping):
    return transform_points(np.array(obj.matrix_world), canonical_positions(motion, mapping))


def _contacts_of(obj, action, mapping):
    found = markers.get_contacts(action)
    if len(found) >= 2:
        return found
    try:
        return pipeline.detect(obj, action, mapping)
    except Exception:                                  # detection is a convenience here
        return found


def build_rows(obj, action, rows, frames=None, start=None, mapping=None):
    """``(frames, start, {row: (poses (C, J, 3) world, contact cells (C,) bool)}, fps,
    {forecast row: MPJPE (C,) in mm against the action})``; joints from the armature's rig
    mapping, or ``mapping`` ({joint: bone})."""
    motion, _ = anim_io.read_motion(obj, action)
    mapping = pipeline.rig_mapping(obj, mapping)       # raises MappingError
    base = _world(obj, motion, mapping)
    first = int(round(motion.frame_start))
    last = first + len(base) - 1
    fps = motion.fps
    contacts = _contacts_of(obj, action, mapping)
    series = {}                                        # row -> (first frame, positions, contacts)
    for row in rows:
        if row in ("original", "ground_truth"):
            series[row] = (first, base, contacts)
        elif row == "retimed":
            if len(contacts) < 2:
                raise GridError(f"the re-timed row needs at least two right-foot contacts on "
                                f"{action.name!r}; found {len(contacts)} (mark or detect them)")
            period = core_retime.resolve_period(contacts, "MEDIAN", fps=fps)
            res = core_retime.retime_motion(motion, contacts, period,
                                            root=pipeline.root_index(motion),
                                            up=pipeline.armature_up(obj))
            series[row] = (int(res.motion.frame_start), _world(obj, res.motion, mapping),
                           res.contacts)
    lo = max([f0 for f0, _, _ in series.values()] + [first])
    hi = min([f0 + len(pos) - 1 for f0, pos, _ in series.values()] + [last])
    predicted = [r for r in rows if r in PREDICTED]
    preds = {}
    if predicted:
        data = ghosts.forecast(obj, action, mapping)       # the ghosts' cached forecast
        need = {}
        for model in predicted:
            if model in data.failed:
                raise GridError(data.failed[model])
            need[model] = data.first + data.first_predictable(model)
        if start is None and frames:
            start = min(frames) - 1
        elif start is None:               # mid-action, with a second of future in every row
            start = min(max(max(need.values()), (lo + hi) // 2 - int(fps / 2)),
                        hi - int(np.ceil(fps)))
        start = int(start)
        for model in predicted:
            if start < need[model]:
                raise GridError(f"history too short for {LABELS[model]} at frame {start}: it "
                                f"needs {need[model] - first + 1} frames, from frame {need[model]}")
        if frames is None:
            frames = sorted({start + int(round(k * fps / data.model_fps)) for k in FUTURE_STEPS})
        horizon = start + data.frames * fps / data.model_fps
        late = [f for f in frames if f <= start or f > horizon + 1e-6]
        if late:
            raise GridError(f"frames {late} are outside the forecast from frame {start} "
                            f"(frames {start + 1}-{int(horizon)})")
        for model in predicted:
            fut = data.prediction(model, start - data.first)
            if fut is None:
                raise GridError(data.failed.get(model, f"{model} cannot predict at {start}"))
            seq = np.concatenate((base[start - first][None], fut), axis=0)   # offset 0 = now
            t = (np.asarray(frames, float) - start) * data.model_fps / fps
            preds[model] = preview.sample_frames(seq, t)[0]
    if frames is None:
        frames = []
        if "retimed" in series:                       # two cycles in quarter-cycle steps
            rc = series["retimed"][2]
            period = float(np.median(np.diff(rc)))
            frames = [f for f in (int(round(rc[0] + j * period / 4)) for j in range(9))
                      if lo <= f <= hi]
        if len(frames) < 3:
            frames = list(np.linspace(lo, hi, 6).round().astype(int))
    frames = [int(f) for f in frames]
    out, errors = {}, {}
    spacing = float(np.median(np.diff(frames))) if len(frames) > 1 else 1.0
    for row in rows:
        if row in preds:
            out[row] = (preds[row], np.zeros(len(frames), bool))
            truth, valid = preview.sample_frames(base, np.asarray(frames, float) - first)
            err = np.linalg.norm(preds[row] - truth, axis=-1).mean(axis=-1) * data.unit_to_mm
            errors[row] = np.where(valid, err, np.nan)
            continue
        f0, pos, rc = series[row]
        t = np.asarray(frames, float) - f0
        values, valid = preview.sample_frames(pos, t)
        if not valid.all():
            bad = [f for f, v in zip(frames, valid) if not v]
            raise GridError(f"frames {bad} are outside the {LABELS[row].lower()} motion "
                            f"(frames {f0}-{f0 + len(pos) - 1})")
        flags = np.zeros(len(frames), bool)
        for c in rc:
            d = np.abs(np.asarray(frames, float) - c)
            if d.min() <= spacing / 2 + 1e-9:
                flags[int(np.argmin(d))] = True
        out[row] = (values, flags)
    return frames, start, out, fps, errors


# ---- layout and render ----------------------------------------------------------------------
def _facing(poses):
    """Mean horizontal facing direction (x, y) of world Z-up poses (N, J, 3)."""
    r = heading_rotation(world_to_yup_mm(poses, 2, 1.0))          # maps heading to +Z (Y up)
    fwd = np.stack((r[:, 2, 0], -r[:, 2, 2]), axis=-1).mean(axis=0)
    n = np.linalg.norm(fwd)
    return fwd / n if n > 1e-9 else np.array([1.0, 0.0])


def _mesh_object(scene, name, verts, faces, color):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.asarray(verts).tolist(), [], faces)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    obj.color = tuple(color) + (1.0,)
    scene.collection.objects.link(obj)
    return obj


def _box(scene, name, lo, hi, color):
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
         (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    f = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    return _mesh_object(scene, name, v, f, color)


def _text(scene, name, body, location, size, align='CENTER', color=(0.05, 0.05, 0.05)):
    curve = bpy.data.curves.new(name, type='FONT')
    curve.body = body
    curve.size = size
    curve.align_x = align
    curve.align_y = 'CENTER'
    obj = bpy.data.objects.new(name, curve)
    obj.location = location
    obj.rotation_euler = (np.pi / 2, 0.0, 0.0)                     # face the -Y camera
    obj.color = tuple(color) + (1.0,)
    scene.collection.objects.link(obj)
    return obj


def _remove_scene(scene, keep_images):
    datas = [o.data for o in scene.objects]
    for obj in list(scene.objects):
        bpy.data.objects.remove(obj)
    world = scene.world
    bpy.data.scenes.remove(scene)
    for data in datas:
        if data is None or data.users:
            continue
        if isinstance(data, bpy.types.Mesh):
            bpy.data.meshes.remove(data)
        elif isinstance(data, bpy.types.Camera):
            bpy.data.cameras.remove(data)
        elif isinstance(data, bpy.types.Curve):
            bpy.data.curves.remove(data)
    if world is not None and world.users == 0:
        bpy.data.worlds.remove(world)
    for img in list(bpy.data.images):
        if img.name not in keep_images and img.type == 'RENDER_RESULT':
            bpy.data.images.remove(img)


def render_grid(obj, action, path, rows="ground_truth,histrep,deftnet", frames=None,
                start=None, progress=None, mapping=None):
    """Render the grid of ``rows`` x ``frames`` of armature ``obj``'s ``action`` to PNG ``path``.

    frames: column frames (None chooses them); start: last observed frame of the forecasts
    (default: just before the first column, or mid-action); mapping: {joint: bone} instead
    of the armature's rig mapping. Returns a :class:`GridResult`.
    Raises GridError, MappingError or AnimIOError with a clear message, before touching
    anything.
    """
    report = progress or (lambda f: None)
    rows = parse_rows(rows)
    path = os.path.abspath(bpy.path.abspath(path))
    check_output(path)
    if action is None:
        obj, action = anim_io.armature_action(obj)
    frames, start, cells, fps, errors = build_rows(obj, action, rows, parse_frames(frames), start,
                                                   mapping)
    report(0.3)
    allposes = np.concatenate([p for p, _ in cells.values()])
    height = preview.figure_height(allposes)
    fx, fy = _facing(cells[rows[0]][0])
    yaw = -np.arctan2(fy, fx)                          # turn the facing to +X (walks right)
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    cell_w, cell_h = 0.9 * height, 1.3 * height
    left = 1.0 * height                                # margin for the row labels
    top = 0.35 * height                                # margin for the frame numbers
    n_rows, n_cols = len(rows), len(frames)
    radius = 0.012 * height
    keep_images = {img.name for img in bpy.data.images}
    scene = bpy.data.scenes.new("DeFT-Net Grid (temporary)")
    t0 = time.perf_counter()
    try:
        # reference for every column: the first non-predicted row's hips, so a forecast's drift shows
        ref_row = next((r for r in rows if r not in PREDICTED), rows[0])
        for r, row in enumerate(rows):
            poses, flags = cells[row]
            ref_poses = poses if row not in PREDICTED else cells[ref_row][0]
            floor = float(np.min(poses[..., 2])) if row not in PREDICTED else \
                float(np.min(cells[ref_row][0][..., 2]))
            z_base = -(r + 1) * cell_h + 0.12 * height          # the row's floor
            for c in range(n_cols):
                centre = np.array([ref_poses[c, _J["hips"], 0], ref_poses[c, _J["hips"], 1], floor])
                p = (poses[c] - centre) @ rot.T + np.array([c * cell_w, 0.0, z_base])
                verts = preview.stick_vertices(p, CANONICAL_PARENTS, radius)
                _mesh_object(scene, f"{row} {frames[c]}", verts, _FACES, COLORS[row])
                if row in errors and np.isfinite(errors[row][c]):
                    _text(scene, f"error {row} {frames[c]}", f"MPJPE {errors[row][c]:.0f} mm",
                          (c * cell_w, -0.5 * height, z_base - 0.075 * height),
                          0.07 * height, color=COLORS[row])
                if flags[c]:
                    foot = p[_J["ankle_r"]]
                    half = 0.07 * height
                    _box(scene, f"contact {row} {frames[c]}",
                         (foot[0] - half, -half, z_base - 0.025 * height),
                         (foot[0] + half, half, z_base - 0.005 * height), CONTACT_COLOR)
            x0, x1 = -0.45 * cell_w, (n_cols - 0.55) * cell_w
            _box(scene, f"floor {row}", (x0, -0.3 * height, z_base - 0.03 * height),
                 (x1, 0.3 * height, z_base - 0.02 * height), (0.55, 0.55, 0.55))
            _text(scene, f"label {row}", LABELS[row],
                  (-0.5 * cell_w - 0.05 * height, -0.5 * height, z_base + 0.5 * height),
                  0.13 * height, align='RIGHT', color=COLORS[row])
        for c, f in enumerate(frames):
            text = f"frame {f}" if start is None or not any(r in PREDICTED for r in rows) else \
                f"frame {f} (+{(f - start) / fps:.2f} s)"
            contact = any(cells[r][1][c] for r in rows)
            _text(scene, f"frame {f}", text, (c * cell_w, -0.5 * height, 0.5 * top),
                  0.1 * height, color=CONTACT_COLOR if contact else (0.05, 0.05, 0.05))
        if any(cells[r][1].any() for r in rows):
            _text(scene, "legend", "red bar: right-foot\ncontact",
                  (-0.5 * cell_w - 0.05 * height, -0.5 * height, 0.5 * top), 0.07 * height,
                  align='RIGHT', color=CONTACT_COLOR)
        report(0.5)
        # camera and render settings
        width_u = left + n_cols * cell_w
        height_u = top + n_rows * cell_h
        x_min, z_max = -0.5 * cell_w - left, top
        units_per_px = cell_h / CELL_PX
        res_x, res_y = int(round(width_u / units_per_px)), int(round(height_u / units_per_px))
        cam_data = bpy.data.cameras.new("DeFT-Net Grid Camera")
        cam_data.type = 'ORTHO'
        cam_data.ortho_scale = max(width_u, height_u)
        cam_data.clip_start, cam_data.clip_end = 0.01 * height, 100.0 * height
        cam = bpy.data.objects.new("DeFT-Net Grid Camera", cam_data)
        cam.location = (x_min + width_u / 2, -20.0 * height, z_max - height_u / 2)
        cam.rotation_euler = (np.pi / 2, 0.0, 0.0)
        scene.collection.objects.link(cam)
        scene.camera = cam
        _write_render(scene, res_x, res_y, path)
        seconds = time.perf_counter() - t0
        report(1.0)
        boxes = {}
        for r in range(n_rows):
            for c in range(n_cols):
                x0 = (c * cell_w - 0.5 * cell_w - x_min) / units_per_px
                y0 = (z_max - (-r * cell_h)) / units_per_px
                boxes[(r, c)] = (int(x0), int(y0), int(x0 + cell_w / units_per_px),
                                 int(y0 + cell_h / units_per_px))
        return GridResult(path, rows, frames, (res_x, res_y), boxes, seconds, start)
    finally:
        _remove_scene(scene, keep_images)


def _write_render(scene, res_x, res_y, path):
    """Render ``scene`` to a temporary PNG beside ``path``, check it and rename it onto ``path``
    (a full disk or a failed render never leaves a broken image under the final name)."""
    output_files.remove_stale(path)
    temporary = output_files.temporary_path(path)
    _setup_render(scene, res_x, res_y, temporary)
    try:
        bpy.ops.render.render(write_still=True, scene=scene.name)
        output_files.check_png(temporary, (res_x, res_y))
    except (RuntimeError, output_files.OutputError) as exc:
        output_files.discard(temporary)
        raise GridError(f"the grid could not be written to {path} "
                        f"({output_files.short_reason(exc)})") from None
    output_files.commit(temporary, path)


def _setup_render(scene, res_x, res_y, path):
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x, scene.render.resolution_y = res_x, res_y
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.filepath = path
    scene.render.use_file_extension = False
    settings = scene.render.image_settings
    settings.file_format = 'PNG'
    settings.color_mode = 'RGB'
    scene.display.shading.light = 'STUDIO'
    scene.display.shading.color_type = 'OBJECT'
    scene.view_settings.view_transform = 'Standard'
    world = bpy.data.worlds.new("DeFT-Net Grid World")
    world.color = (1.0, 1.0, 1.0)
    scene.world = world
