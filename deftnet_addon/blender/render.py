"""Comparison grids: stick figures of several motions (rows) at several frames (columns),
rendered headless with Workbench into one PNG.

Rows: ``original`` (the action), ``retimed`` (the action re-timed to its median cycle, as in
the paper's Figure 2), ``ground_truth`` (the action, as the reference of predictions),
``histrep`` and ``deftnet`` (each model's 1-second forecast from the history that ends at
``start``). Every cell is laid out in one temporary scene and seen by one orthographic
side-view camera, so every cell has exactly the same scale and view; row labels and frame
numbers are text objects, each row has a floor line, a red marker under the right foot
flags the cell nearest to each right-foot contact, and each forecast cell shows its MPJPE
against the action. Where everything goes is :mod:`core.grid_layout`; this module only
turns that layout into Blender objects, a camera and render settings. Everything temporary
(scene, objects, meshes, camera, world, render result) is removed afterwards, so the user's
scene is left as it was.
"""
import os
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union

import bpy
import numpy as np

from ..core import grid_layout, output_files, preview
from ..core import retime as core_retime
from ..core.errors import DeftNetError
from ..core.features import canonical_positions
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
FLOOR_COLOR = (0.55, 0.55, 0.55)
TEXT_COLOR = (0.05, 0.05, 0.05)
FUTURE_STEPS = (1, 5, 10, 15, 20, 25)
_J = {n: i for i, n in enumerate(CANONICAL_JOINTS)}
RowCells = Dict[str, Tuple[np.ndarray, np.ndarray]]    # {row: (poses (C, J, 3), contacts (C,))}
_FACES = preview.stick_topology(CANONICAL_PARENTS)[2]


class GridError(DeftNetError, ValueError):
    """A grid that cannot be rendered (bad rows or frames, history too short, bad path)."""


@dataclass
class GridResult:
    """path; rows; frames (column frames); size (width, height) px; cells: {(row, col):
    (x0, y0, x1, y1)} pixel boxes with the origin at the top left; seconds spent rendering;
    start: the forecasts' last observed frame (as given, or None, without forecast rows)."""
    path: str
    rows: List[str]
    frames: List[int]
    size: Tuple[int, int]
    cells: Dict[Tuple[int, int], grid_layout.PixelBox] = field(default_factory=dict)
    seconds: float = 0.0
    start: Optional[int] = None


def parse_rows(text: Union[str, Sequence[str]]) -> List[str]:
    """Row names from ``"a,b"`` (or a list); raises GridError on unknown or empty rows."""
    items = [r.strip() for r in (text.split(",") if isinstance(text, str) else text) if r.strip()]
    if not items:
        raise GridError("no rows given; use e.g. original,retimed or ground_truth,histrep,deftnet")
    bad = [r for r in items if r not in ROWS]
    if bad:
        raise GridError(f"unknown row(s) {', '.join(bad)}; use {', '.join(ROWS)}")
    return items


def parse_frames(text: Union[None, str, Sequence[int]]) -> Optional[List[int]]:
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


def check_output(path: str) -> None:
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
@dataclass
class _Clip:
    """An action's canonical joints in world space, and what its rows are made from."""
    obj: object
    action: object
    motion: object
    mapping: dict
    base: np.ndarray                                   # (F, J, 3) world, frames first..last
    first: int
    last: int
    contacts: list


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


def _frame_range(motion, count):
    """First and last frame of ``count`` samples of ``motion``."""
    first = int(round(motion.frame_start))
    return first, first + count - 1


def _series(clip, row):
    """``(first frame, world poses (F, J, 3), contacts)`` of a row made from the action."""
    if row != "retimed":
        return clip.first, clip.base, clip.contacts
    if len(clip.contacts) < 2:
        raise GridError(f"the re-timed row needs at least two right-foot contacts on "
                        f"{clip.action.name!r}; found {len(clip.contacts)} (mark or detect them)")
    period = core_retime.resolve_period(clip.contacts, "MEDIAN", fps=clip.motion.fps)
    res = core_retime.retime_motion(clip.motion, clip.contacts, period,
                                    root=pipeline.root_index(clip.motion),
                                    up=pipeline.armature_up(clip.obj))
    return int(res.motion.frame_start), _world(clip.obj, res.motion, clip.mapping), res.contacts


def _forecast_start(clip, data, models, frames, start, lo, hi):
    """The last observed frame of the forecasts; raises GridError when a model's history
    is too short there."""
    need = {}
    for model in models:
        if model in data.failed:
            raise GridError(data.failed[model])
        need[model] = data.first + data.first_predictable(model)
    fps = clip.motion.fps
    if start is None and frames:
        start = min(frames) - 1
    elif start is None:               # mid-action, with a second of future in every row
        start = min(max(max(need.values()), (lo + hi) // 2 - int(fps / 2)),
                    hi - int(np.ceil(fps)))
    start = int(start)
    for model, frame in need.items():
        if start < frame:
            raise GridError(f"history too short for {LABELS[model]} at frame {start}: it "
                            f"needs {frame - clip.first + 1} frames, from frame {frame}")
    return start


def _forecasts(clip, models, frames, start, lo, hi):
    """``(frames, start, {model: (poses, no contacts)}, {model: MPJPE (C,) mm})`` of the
    forecast rows; frames default to 1-25 model steps after ``start``."""
    fps = clip.motion.fps
    data = ghosts.forecast(clip.obj, clip.action, clip.mapping)     # the ghosts' cached forecast
    start = _forecast_start(clip, data, models, frames, start, lo, hi)
    if frames is None:
        frames = sorted({start + int(round(k * fps / data.model_fps)) for k in FUTURE_STEPS})
    horizon = start + data.frames * fps / data.model_fps
    late = [f for f in frames if f <= start or f > horizon + 1e-6]
    if late:
        raise GridError(f"frames {late} are outside the forecast from frame {start} "
                        f"(frames {start + 1}-{int(horizon)})")
    truth, valid = preview.sample_frames(clip.base, np.asarray(frames, float) - clip.first)
    t = (np.asarray(frames, float) - start) * data.model_fps / fps
    cells, errors = {}, {}
    for model in models:
        fut = data.prediction(model, start - data.first)
        if fut is None:
            raise GridError(data.failed.get(model, f"{model} cannot predict at {start}"))
        seq = np.concatenate((clip.base[start - clip.first][None], fut), axis=0)  # offset 0 = now
        poses = preview.sample_frames(seq, t)[0]
        err = np.linalg.norm(poses - truth, axis=-1).mean(axis=-1) * data.unit_to_mm
        cells[model] = (poses, np.zeros(len(frames), bool))
        errors[model] = np.where(valid, err, np.nan)
    return frames, start, cells, errors


def _default_frames(series, lo, hi):
    """Two re-timed cycles in quarter-cycle steps, else six frames across ``lo``-``hi``."""
    frames = []
    if "retimed" in series:
        rc = series["retimed"][2]
        period = float(np.median(np.diff(rc)))
        frames = [f for f in (int(round(rc[0] + j * period / 4)) for j in range(9))
                  if lo <= f <= hi]
    if len(frames) < 3:
        frames = list(np.linspace(lo, hi, 6).round().astype(int))
    return frames


def _contact_cells(frames, contacts):
    """(C,) bool: the column nearest to each contact, where one lies within half a step."""
    at = np.asarray(frames, float)
    spacing = float(np.median(np.diff(at))) if len(at) > 1 else 1.0
    flags = np.zeros(len(at), bool)
    for c in contacts:
        d = np.abs(at - c)
        if d.min() <= spacing / 2 + 1e-9:
            flags[int(np.argmin(d))] = True
    return flags


def _sampled(series, row, frames):
    """``(poses (C, J, 3), contact cells (C,))`` of a row made from the action at ``frames``."""
    f0, pos, contacts = series
    values, valid = preview.sample_frames(pos, np.asarray(frames, float) - f0)
    if not valid.all():
        bad = [f for f, v in zip(frames, valid) if not v]
        raise GridError(f"frames {bad} are outside the {LABELS[row].lower()} motion "
                        f"(frames {f0}-{f0 + len(pos) - 1})")
    return values, _contact_cells(frames, contacts)


def build_rows(obj: bpy.types.Object, action: bpy.types.Action, rows: Sequence[str],
               frames: Optional[Sequence[int]] = None, start: Optional[int] = None,
               mapping: Optional[Dict[str, str]] = None
               ) -> Tuple[List[int], Optional[int], RowCells, float, Dict[str, np.ndarray]]:
    """``(frames, start, {row: (poses (C, J, 3) world, contact cells (C,) bool)}, fps,
    {forecast row: MPJPE (C,) in mm against the action})``; joints from the armature's rig
    mapping, or ``mapping`` ({joint: bone})."""
    motion, _ = anim_io.read_motion(obj, action)
    mapping = pipeline.rig_mapping(obj, mapping)       # raises MappingError
    base = _world(obj, motion, mapping)
    first, last = _frame_range(motion, len(base))
    clip = _Clip(obj, action, motion, mapping, base, first, last,
                 _contacts_of(obj, action, mapping))
    series = {row: _series(clip, row) for row in rows if row not in PREDICTED}
    lo = max([f0 for f0, _, _ in series.values()] + [first])
    hi = min([f0 + len(pos) - 1 for f0, pos, _ in series.values()] + [last])
    predicted = [r for r in rows if r in PREDICTED]
    forecasts, errors = {}, {}
    if predicted:
        frames, start, forecasts, errors = _forecasts(clip, predicted, frames, start, lo, hi)
    if frames is None:
        frames = _default_frames(series, lo, hi)
    frames = [int(f) for f in frames]
    out = {row: forecasts[row] if row in forecasts else _sampled(series[row], row, frames)
           for row in rows}
    return frames, start, out, motion.fps, errors


# ---- the scene ------------------------------------------------------------------------------
def _mesh_object(scene, name, verts, faces, color):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.asarray(verts).tolist(), [], faces)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    obj.color = tuple(color) + (1.0,)
    scene.collection.objects.link(obj)
    return obj


def _box(scene, name, box, color):
    (x0, y0, z0), (x1, y1, z1) = box.lo, box.hi
    v = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
         (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    f = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    return _mesh_object(scene, name, v, f, color)


def _text(scene, name, body, spot, color=TEXT_COLOR):
    curve = bpy.data.curves.new(name, type='FONT')
    curve.body = body
    curve.size = spot.size
    curve.align_x = spot.align
    curve.align_y = 'CENTER'
    obj = bpy.data.objects.new(name, curve)
    obj.location = spot.location
    obj.rotation_euler = (np.pi / 2, 0.0, 0.0)                     # face the -Y camera
    obj.color = tuple(color) + (1.0,)
    scene.collection.objects.link(obj)
    return obj


def _add_rows(scene, layout, rows, frames, cells, errors):
    """Every row's figures, contact bars, error notes, floor line and label."""
    rotation = grid_layout.facing_rotation(cells[rows[0]][0])       # walks to the right
    # reference for every column: the first non-predicted row's hips, so a forecast's drift shows
    ref_row = next((r for r in rows if r not in PREDICTED), rows[0])
    for r, row in enumerate(rows):
        poses, flags = cells[row]
        anchors = cells[ref_row][0] if row in PREDICTED else poses
        placed = grid_layout.place_poses(poses, anchors, float(np.min(anchors[..., 2])),
                                         rotation, layout.cell_origins(r))
        verts = preview.stick_vertices(placed, CANONICAL_PARENTS, layout.bone_radius)
        for c, frame in enumerate(frames):
            _mesh_object(scene, f"{row} {frame}", verts[c], _FACES, COLORS[row])
            if row in errors and np.isfinite(errors[row][c]):
                _text(scene, f"error {row} {frame}", f"MPJPE {errors[row][c]:.0f} mm",
                      layout.error_note(r, c), COLORS[row])
            if flags[c]:
                _box(scene, f"contact {row} {frame}",
                     layout.contact_bar(r, placed[c, _J["ankle_r"], 0]), CONTACT_COLOR)
        _box(scene, f"floor {row}", layout.floor_line(r), FLOOR_COLOR)
        _text(scene, f"label {row}", LABELS[row], layout.row_label(r), COLORS[row])


def _add_headers(scene, layout, rows, frames, cells, start, fps):
    """Frame numbers over the columns (red over a contact) and the contact bars' legend."""
    forecast = start is not None and any(r in PREDICTED for r in rows)
    for c, f in enumerate(frames):
        text = f"frame {f} (+{(f - start) / fps:.2f} s)" if forecast else f"frame {f}"
        contact = any(cells[r][1][c] for r in rows)
        _text(scene, f"frame {f}", text, layout.frame_header(c),
              CONTACT_COLOR if contact else TEXT_COLOR)
    if any(cells[r][1].any() for r in rows):
        _text(scene, "legend", "red bar: right-foot\ncontact", layout.legend(), CONTACT_COLOR)


def _add_camera(scene, layout):
    frame = layout.camera()
    cam_data = bpy.data.cameras.new("DeFT-Net Grid Camera")
    cam_data.type = 'ORTHO'
    cam_data.ortho_scale = frame.ortho_scale
    cam_data.clip_start, cam_data.clip_end = frame.clip_start, frame.clip_end
    cam = bpy.data.objects.new("DeFT-Net Grid Camera", cam_data)
    cam.location = frame.location
    cam.rotation_euler = (np.pi / 2, 0.0, 0.0)                     # looks along +Y
    scene.collection.objects.link(cam)
    scene.camera = cam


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


def render_grid(obj: bpy.types.Object, action: Optional[bpy.types.Action], path: str,
                rows: Union[str, Sequence[str]] = "ground_truth,histrep,deftnet",
                frames: Union[None, str, Sequence[int]] = None, start: Optional[int] = None,
                progress: Optional[Callable[[float], None]] = None,
                mapping: Optional[Dict[str, str]] = None) -> GridResult:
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
    height = preview.figure_height(np.concatenate([p for p, _ in cells.values()]))
    layout = grid_layout.GridLayout(len(rows), len(frames), height)
    keep_images = {img.name for img in bpy.data.images}
    scene = bpy.data.scenes.new("DeFT-Net Grid (temporary)")
    t0 = time.perf_counter()
    try:
        _add_rows(scene, layout, rows, frames, cells, errors)
        _add_headers(scene, layout, rows, frames, cells, start, fps)
        report(0.5)
        _add_camera(scene, layout)
        _write_render(scene, *layout.size, path)
        seconds = time.perf_counter() - t0
        report(1.0)
        return GridResult(path, rows, frames, layout.size, layout.pixel_boxes(), seconds, start)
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
