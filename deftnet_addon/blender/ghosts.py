"""Prediction ghosts: stick figures of each model's predicted future (and of the real
future) at chosen offsets after the playhead, as real scene data: the scene view of the
forecast service :mod:`..core.forecast`.

Every ghost is a small mesh object in the collection ``"DeFT-Net Ghosts"`` (not selectable,
tagged with the custom property ``deftnet_ghost = "<row>:<offset>"``), coloured by object
colour and by a material's viewport colour (so both Workbench colour modes show it). A
``@persistent`` ``frame_change_post`` handler moves the vertices in place
(``foreach_set``) whenever the frame changes.

This module reads the armature (its action sampled into world-space canonical joints) and
asks the one :class:`~..core.forecast.ForecastService` for the forecast, which predicts
each frame on the fly the first time it is shown or in chunks when baked (:func:`bake_job`).
Forecasts are dropped on undo/redo, on file load, when the action is edited, and when the
armature moves, its rig mapping changes or the action changes. What each scene's ghosts
last showed (the readout) is kept per scene.
"""
from dataclasses import dataclass, field
from typing import Optional

import bpy
import mathutils
import numpy as np
from bpy.app.handlers import persistent

from ..core import forecast as core_forecast
from ..core import preview
from ..core.errors import DeftNetError
from ..core.features import canonical_positions
from ..core.forecast import MODELS, TRUTH, Forecast, ForecastKey
from ..core.motion import transform_points
from ..core.skeleton import CANONICAL_JOINTS, CANONICAL_PARENTS
from . import anim_io, markers, nla_time, pipeline

COLLECTION = "DeFT-Net Ghosts"
TAG = "deftnet_ghost"
LABEL_TAG = "deftnet_ghost_label"
ROW_LABELS = {TRUTH: "Truth", "histrep": "HistRep", "deftnet": "DeFT-Net"}
ROW_SIDE = {TRUTH: 0.0, "histrep": -1.0, "deftnet": 1.0}   # where Spread moves a row (+ = left)
SIDES = 4
AUTO_BAKE_FRAMES = 1000                          # Show Ghosts bakes actions up to this long
_TOPOLOGY = preview.stick_topology(CANONICAL_PARENTS, SIDES)
_HEAD = CANONICAL_JOINTS.index("head")

_service = core_forecast.ForecastService()


# ---- the prediction service -------------------------------------------------------------
def set_predictor(predictor) -> None:
    """Use ``predictor`` (a :class:`~..core.predict.Predictor` or look-alike) instead of the
    shipped models; ``None`` goes back to the shipped ones. Drops every forecast."""
    _service.set_predictor(predictor)


def _threads():
    try:
        from .. import preferences
        return int(preferences.get(bpy.context).threads)
    except (KeyError, AttributeError):
        return 1


def get_predictor(thread_count: Optional[int] = None):
    """The shared predictor (sessions created once per thread count, default: the
    preferences'); raises ForecastError."""
    return _service.predictor(_threads() if thread_count is None else thread_count)


def forecast_key(obj, action, mapping: Optional[dict] = None) -> ForecastKey:
    """What the forecast of armature ``obj``'s ``action`` depends on (with ``mapping``,
    {joint: bone}, over the armature's mapping table)."""
    matrix = tuple(round(v, 6) for row in obj.matrix_world for v in row)
    table = tuple(sorted(pipeline.stored_mapping(obj).items())) + \
        tuple(sorted((mapping or {}).items()))
    return ForecastKey(obj.name, action.name, tuple(action.frame_range), matrix, table)


def _motion(obj, action, mapping):
    motion, _ = anim_io.read_motion(obj, action)
    joints = pipeline.rig_mapping(obj, mapping)          # raises MappingError
    positions = transform_points(np.array(obj.matrix_world), canonical_positions(motion, joints))
    return core_forecast.ActionMotion(positions, int(round(motion.frame_start)),
                                      float(motion.fps), markers.get_contacts(action))


def forecast(obj, action, mapping: Optional[dict] = None) -> Forecast:
    """The cached forecast of armature ``obj``'s ``action`` (built on first use), joints
    from the rig mapping or ``mapping``. Raises ForecastError, MappingError, AnimIOError."""
    return _service.forecast(forecast_key(obj, action, mapping),
                             lambda: _motion(obj, action, mapping), _threads())


def cached_forecast(obj, action) -> Optional[Forecast]:
    """The forecast of ``obj``'s ``action`` if it is cached (nothing is computed)."""
    return _service.cached(forecast_key(obj, action))


def invalidate(action_name: Optional[str] = None) -> None:
    """Drop cached forecasts (of one action, or all)."""
    _service.invalidate(action_name)


# ---- what each scene shows ------------------------------------------------------------------
@dataclass
class _SceneView:
    """What the ghosts of one scene last showed, and whether a render of it is running."""
    frame: Optional[int] = None
    offsets: list = field(default_factory=list)
    errors: dict = field(default_factory=dict)
    messages: dict = field(default_factory=dict)
    forecast: Optional[Forecast] = None
    rendering: bool = False

    def show_error(self, message):
        self.errors, self.messages = {}, {"all": message}


_views = {}                                      # scene.as_pointer() -> _SceneView


def _view(scene) -> _SceneView:
    return _views.setdefault(scene.as_pointer(), _SceneView())


def target(scene) -> tuple:
    """``(armature, action)`` the ghosts of ``scene`` follow; raises AnimIOError."""
    return anim_io.armature_action(scene.deftnet.ghosts.armature)


def rows(settings) -> list:
    """Ghost rows shown with ``settings``: enabled models, then the truth."""
    out = [m for m in MODELS if getattr(settings, f"show_{m}")]
    if settings.show_ground_truth:
        out.append(TRUTH)
    return out


def future_poses(scene, frame: Optional[int] = None) -> core_forecast.FrameForecast:
    """The interface ghosts and tests share: the rows of the settings at action frame ``frame``
    (default: the one the playhead is at, through the NLA in tweak mode) as a FrameForecast
    (world poses); also stores the scene's readout.
    Raises ForecastError / MappingError / AnimIOError."""
    settings = scene.deftnet.ghosts
    obj, action = target(scene)
    data = forecast(obj, action)
    offsets = preview.ghost_offsets(min(settings.horizon, data.frames), settings.spacing)
    if frame is None:
        frame = nla_time.nearest_action_frame(obj, scene.frame_current)
    shown = data.future(frame, rows(settings), offsets)
    view = _view(scene)
    view.frame, view.offsets, view.forecast = shown.frame, list(offsets), data
    view.errors, view.messages = shown.errors, shown.messages
    return shown


def readout(scene=None) -> dict:
    """The last update of ``scene`` (default: the context's): ``{"frame", "offsets",
    "errors": {model: mm (K,)}, "messages": {row: text}, "data": its Forecast}``."""
    view = _view(bpy.context.scene if scene is None else scene)
    return {"frame": view.frame, "offsets": view.offsets, "errors": view.errors,
            "messages": view.messages, "data": view.forecast}


# ---- scene objects --------------------------------------------------------------------------
def collection(scene, create: bool = True):
    """The ghost collection linked to ``scene`` (created on demand)."""
    coll = bpy.data.collections.get(COLLECTION)
    if coll is None and create:
        coll = bpy.data.collections.new(COLLECTION)
        coll.hide_select = True
        coll.color_tag = 'COLOR_05'
    if coll is not None and create and coll.name not in scene.collection.children:
        scene.collection.children.link(coll)
    return coll


def _tagged_objects(scene, key):
    """``{value of custom property key: object}`` in the ghost collection."""
    coll = collection(scene, create=False)
    return {} if coll is None else {o[key]: o for o in coll.objects if key in o}


def ghost_objects(scene) -> dict:
    """``{tag: object}`` of existing ghosts."""
    return _tagged_objects(scene, TAG)


def _tag(row, offset):
    return f"{row}:{int(offset)}"


def _row_color(settings, row):
    return tuple(getattr(settings, f"color_{row}"))


def _new_ghost(coll, row, offset):
    name = f"Ghost {ROW_LABELS[row]} +{int(offset):02d}"
    mesh = bpy.data.meshes.new(name)
    n, edges, faces = _TOPOLOGY
    mesh.from_pydata(np.zeros((n, 3)).tolist(), edges, faces)
    mesh.update()
    mat = bpy.data.materials.new(name)
    mesh.materials.append(mat)
    obj = bpy.data.objects.new(name, mesh)
    obj[TAG] = _tag(row, offset)
    obj.hide_select = True
    coll.objects.link(obj)
    return obj


def _remove_object(obj):
    data = obj.data
    mats = [m for m in getattr(data, "materials", ()) if m is not None]
    bpy.data.objects.remove(obj)
    if data is not None and data.users == 0:
        (bpy.data.meshes if isinstance(data, bpy.types.Mesh) else bpy.data.curves).remove(data)
    for mat in mats:
        if mat.users == 0:
            bpy.data.materials.remove(mat)


def label_objects(scene) -> dict:
    """``{row: text object}`` of the row labels shown above the furthest ghost."""
    return _tagged_objects(scene, LABEL_TAG)


def _new_label(coll, row):
    name = f"Ghost label {ROW_LABELS[row]}"
    curve = bpy.data.curves.new(name, type='FONT')
    curve.body = ROW_LABELS[row]
    curve.align_x = 'CENTER'
    obj = bpy.data.objects.new(name, curve)
    obj[LABEL_TAG] = row
    obj.hide_select = True
    coll.objects.link(obj)
    return obj


def sync_objects(scene) -> dict:
    """Create/remove ghost objects to match the settings and colour them; returns
    ``{tag: object}``."""
    settings = scene.deftnet.ghosts
    coll = collection(scene)
    offsets = preview.ghost_offsets(settings.horizon, settings.spacing)
    wanted = {_tag(r, k): (r, k) for r in rows(settings) for k in offsets}
    existing = ghost_objects(scene)
    for tag in set(existing) - set(wanted):
        _remove_object(existing.pop(tag))
    for tag, (row, k) in wanted.items():
        if tag not in existing:
            existing[tag] = _new_ghost(coll, row, k)
    labels = label_objects(scene)
    for row in set(labels) - set(rows(settings)):
        _remove_object(labels.pop(row))
    for row in rows(settings):
        label = labels.get(row) or _new_label(coll, row)
        label.color = _row_color(settings, row) + (1.0,)
        colors = preview.fade_colors(_row_color(settings, row), len(offsets), settings.fade)
        for k, rgba in zip(offsets, colors):
            obj = existing[_tag(row, k)]
            obj.color = rgba
            for mat in obj.data.materials:
                if mat is not None:
                    mat.diffuse_color = rgba
    return existing


def _set_hidden(obj, hidden):
    if obj.hide_viewport != hidden:
        obj.hide_viewport = hidden
    if obj.hide_render != hidden:
        obj.hide_render = hidden


def update(scene) -> bool:
    """Move every ghost of ``scene`` to the current frame's poses (vertices in place);
    False (ghosts hidden, the reason in the readout) when there is nothing to show."""
    settings = scene.deftnet.ghosts
    objects = ghost_objects(scene)
    try:
        shown = future_poses(scene)
    except Exception as exc:                           # never raise out of a handler
        _view(scene).show_error(str(exc))
        for obj in objects.values():
            _set_hidden(obj, True)
        return False
    data = _view(scene).forecast
    i = data.index(shown.frame)
    left = preview.lateral_axis(data.positions[i], CANONICAL_JOINTS) if i is not None else 0.0
    labels = label_objects(scene)
    for row, figure in shown.poses.items():
        verts = None
        if figure is not None:
            shift = settings.spread * data.height * ROW_SIDE[row] * left
            verts = preview.stick_vertices(np.nan_to_num(figure) + shift, CANONICAL_PARENTS,
                                           settings.thickness * data.height, sides=SIDES)
        visible = [verts is not None and not np.isnan(figure[n, 0, 0])
                   for n in range(len(shown.offsets))]
        _move_row(objects, row, shown.offsets, verts, visible)
        label = labels.get(row)
        if label is not None:
            _set_hidden(label, not any(visible))
            if any(visible):
                last = max(n for n, v in enumerate(visible) if v)
                _place_label(label, verts[last][_HEAD], left, data.height)
    _tag_redraw()
    return True


def _move_row(objects, row, offsets, verts, visible):
    """Copy the stick figures ``verts`` (K, V, 3) into the row's ghosts; hide the others."""
    for n, k in enumerate(offsets):
        obj = objects.get(_tag(row, k))
        if obj is None:
            continue
        _set_hidden(obj, not visible[n])
        if visible[n]:
            obj.data.vertices.foreach_set("co", verts[n].astype(np.float32).ravel())
            obj.data.update()


def _place_label(label, head, left, height):
    """Stand ``label`` upright above ``head``, reading along the figure's walking direction."""
    size = 0.09 * height
    if abs(label.data.size - size) > 1e-6 * height:
        label.data.size = size
    up = np.array([0.0, 0.0, 1.0])
    left = np.asarray(left, dtype=np.float64) * np.ones(3)
    fwd = np.cross(left, up)
    fwd = fwd / np.linalg.norm(fwd) if np.linalg.norm(fwd) > 1e-9 else np.array([1.0, 0.0, 0.0])
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = fwd, up, np.cross(fwd, up)
    m[:3, 3] = head + up * 0.18 * height
    label.matrix_world = mathutils.Matrix(m.tolist())


def _tag_redraw():
    wm = bpy.context.window_manager
    if wm is None:
        return
    for window in wm.windows:
        if window.screen is None:
            continue
        for area in window.screen.areas:
            if area.type == 'VIEW_3D':
                area.tag_redraw()


def show(scene, obj) -> None:
    """Make ghosts follow armature ``obj`` in ``scene`` (checks the rig, builds objects)."""
    settings = scene.deftnet.ghosts
    old = settings.armature
    settings.armature = obj
    try:
        future_poses(scene)                            # raises on a bad rig / no model
    except Exception:
        settings.armature = old
        raise
    settings.enabled = True
    sync_objects(scene)
    update(scene)


def clear(scene) -> None:
    """Remove every ghost object, its mesh and material, and the collection."""
    settings = scene.deftnet.ghosts
    settings.enabled = False
    coll = collection(scene, create=False)
    if coll is not None:
        for obj in list(coll.objects):
            _remove_object(obj)
        bpy.data.collections.remove(coll)
    _views[scene.as_pointer()] = _SceneView(rendering=_view(scene).rendering)


def bake_job(scene, obj=None) -> core_forecast.BakeJob:
    """A bake of the whole action of ``obj`` (default: the ghosts' armature) for every
    enabled model, to run chunk by chunk (:class:`~..core.forecast.BakeJob`)."""
    settings = scene.deftnet.ghosts
    obj, action = target(scene) if obj is None else anim_io.armature_action(obj)
    return _service.bake_job(forecast(obj, action),
                             [m for m in MODELS if getattr(settings, f"show_{m}")])


def bake(scene, obj=None, progress=None) -> int:
    """Bake now (see :func:`bake_job`), calling ``progress(frames done)`` after each chunk;
    returns the number of predictions made."""
    return bake_job(scene, obj).run(progress)


def settings_changed(scene) -> None:
    """Property update callback: rebuild objects and refresh (predictions stay cached)."""
    if scene.deftnet.ghosts.enabled and ghost_objects(scene):
        sync_objects(scene)
        update(scene)


# ---- handlers -------------------------------------------------------------------------------
def _edits_are_safe(scene):
    """Whether a frame handler may edit meshes now. A render started from the interface
    reads scene data from another thread, so ghosts are left alone then unless the
    interface is locked (Render > Lock Interface); in background mode the render runs
    between the handlers, so editing is safe."""
    return not _view(scene).rendering or bpy.app.background or scene.render.use_lock_interface


@persistent
def _on_frame_change(scene, depsgraph=None):
    try:
        if scene.deftnet.ghosts.enabled and _edits_are_safe(scene):
            update(scene)                              # never break playback: errors are shown
    except (DeftNetError, ReferenceError, RuntimeError, AttributeError) as exc:
        _view(scene).show_error(f"ghosts not updated: {exc}")


@persistent
def _on_render_start(scene, *_args):
    _view(scene).rendering = True


@persistent
def _on_render_end(scene, *_args):
    _view(scene).rendering = False
    _on_frame_change(scene)


def _refresh_current_scene():
    scene = bpy.context.scene
    if scene is not None and scene.deftnet.ghosts.enabled and ghost_objects(scene):
        update(scene)


@persistent
def _on_load(*_args):
    invalidate()
    _views.clear()                                     # the scenes of the old file are gone
    _refresh_current_scene()


@persistent
def _on_undo_redo(*_args):
    invalidate()
    _refresh_current_scene()


@persistent
def _on_depsgraph_update(scene, depsgraph=None):
    cached = _service.actions()
    if depsgraph is None or not cached:
        return
    for upd in depsgraph.updates:
        if isinstance(upd.id, bpy.types.Action) and upd.id.name in cached:
            invalidate(upd.id.name)


HANDLERS = (
    ("frame_change_post", _on_frame_change),
    ("load_post", _on_load),
    ("undo_post", _on_undo_redo),
    ("redo_post", _on_undo_redo),
    ("depsgraph_update_post", _on_depsgraph_update),
    ("render_init", _on_render_start),
    ("render_complete", _on_render_end),
    ("render_cancel", _on_render_end),
)


def _ours(fn, mine):
    return getattr(fn, "__name__", None) == mine.__name__ and \
        getattr(fn, "__module__", "").endswith("blender.ghosts")


def remove_handlers() -> None:
    """Remove this module's handlers (also stale copies left by an earlier load)."""
    for name, fn in HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        for h in [h for h in handlers if _ours(h, fn)]:
            handlers.remove(h)


def register():
    remove_handlers()
    for name, fn in HANDLERS:
        getattr(bpy.app.handlers, name).append(fn)


def unregister():
    remove_handlers()
    _views.clear()
    _service.close()
