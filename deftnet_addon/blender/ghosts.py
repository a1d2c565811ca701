"""Prediction ghosts: stick figures of each model's predicted future (and of the real
future) at chosen offsets after the playhead, as real scene data.

Every ghost is a small mesh object in the collection ``"DeFT-Net Ghosts"`` (not selectable,
tagged with the custom property ``deftnet_ghost = "<row>:<offset>"``), coloured by object
colour and by a material's viewport colour (so both Workbench colour modes show it). A
``@persistent`` ``frame_change_post`` handler moves the vertices in place
(``foreach_set``) whenever the frame changes.

Predictions come from :class:`~..core.predict.Predictor` and are cached per armature and
action in numpy (``(frames, rollout, joints, 3)`` per model, NaN where not computed yet):
:func:`bake` fills the cache for the whole action in batches; otherwise each frame is
predicted on the fly the first time it is shown. The cache is dropped on undo/redo, on file
load, when the action is edited, and when the armature moves or the action changes.
"""
import bpy
import mathutils
import numpy as np
from bpy.app.handlers import persistent

from ..core import preview
from ..core.errors import DeftNetError
from ..core.features import canonical_positions, resample, world_to_yup_mm
from ..core.motion import transform_points
from ..core.skeleton import CANONICAL_JOINTS, CANONICAL_PARENTS
from . import anim_io, markers, pipeline

COLLECTION = "DeFT-Net Ghosts"
TAG = "deftnet_ghost"
LABEL_TAG = "deftnet_ghost_label"
TRUTH = "ground_truth"
MODELS = ("histrep", "deftnet")                  # keys of models.json, in display order
ROW_LABELS = {TRUTH: "Truth", "histrep": "HistRep", "deftnet": "DeFT-Net"}
ROW_SIDE = {TRUTH: 0.0, "histrep": -1.0, "deftnet": 1.0}   # where Spread moves a row (+ = left)
SIDES = 4
AUTO_BAKE_FRAMES = 1000                          # Show Ghosts bakes actions up to this long
TOPOLOGY = preview.stick_topology(CANONICAL_PARENTS, SIDES)


class GhostError(DeftNetError, ValueError):
    """Ghosts that cannot be shown (no armature, no action, unmappable rig, no model)."""


# ---- predictor ------------------------------------------------------------------------------
_predictor = {"instance": None, "threads": None, "override": None}


def set_predictor(predictor):
    """Use ``predictor`` (a :class:`~..core.predict.Predictor` or look-alike) instead of the
    shipped models; ``None`` goes back to the shipped ones. Clears the cache."""
    _predictor["override"] = predictor
    invalidate()


def get_predictor(threads=1):
    """The shared Predictor (sessions created once per thread count); raises GhostError."""
    if _predictor["override"] is not None:
        return _predictor["override"]
    if _predictor["instance"] is None or _predictor["threads"] != threads:
        try:
            from ..core import predict
        except ImportError as exc:
            raise GhostError(f"the predictors are not installed: {exc}") from None
        try:
            _predictor["instance"] = predict.Predictor(threads=threads)
        except Exception as exc:                       # PredictError, ModelConfigError
            raise GhostError(str(exc)) from None
        _predictor["threads"] = threads
    return _predictor["instance"]


def _threads():
    try:
        from .. import preferences
        return int(preferences.get(bpy.context).threads)
    except (KeyError, AttributeError):
        return 1


def rollout_frames(predictor):
    """Model frames of one rollout (the longest horizon a ghost can show)."""
    return int(predictor.config.get("rollout_frames", 25))


# ---- per-action data and prediction cache ------------------------------------------------
class ActionData:
    """World-space canonical joints of one action on one armature, and its predictions.

    positions (F, J, 3) world units; first: frame number of index 0; fps; unit_to_mm;
    period (source frames) and period_source for DeFT; baked {model: (F, T, J, 3) float32}
    with NaN rows where no prediction exists yet; failed {model: message}. The joints are
    the armature's rig mapping (or ``mapping``, {joint: bone}).
    """

    def __init__(self, obj, action, predictor, mapping=None):
        motion, _ = anim_io.read_motion(obj, action)
        world = np.array(obj.matrix_world)
        self.key = data_key(obj, action)
        joints = pipeline.rig_mapping(obj, mapping)
        self.positions = transform_points(world, canonical_positions(motion, joints))
        self.first = int(round(motion.frame_start))
        self.fps = float(motion.fps)
        self.unit_to_mm = preview.guess_unit_to_mm(self.positions)
        self.height = preview.figure_height(self.positions)
        self.contacts = markers.get_contacts(action)
        self.model_fps = float(predictor.fps)
        self.frames = rollout_frames(predictor)
        self.period, self.period_source, self.period_error = None, "", ""
        try:
            whole = resample(world_to_yup_mm(self.positions, 2, self.unit_to_mm), self.fps,
                             self.model_fps, end_aligned=False)
            p, src = predictor.resolve_period(whole, None, self.contacts, self.fps)
            self.period, self.period_source = p * self.fps / self.model_fps, src
        except Exception as exc:                       # PredictError: no contacts, too short
            self.period_error = str(exc)
        f = len(self.positions)
        self.baked = {}
        self.failed = {}
        self.need = {}
        for model in MODELS:
            if model not in getattr(predictor, "sessions", {}):
                self.failed[model] = f"model {model!r} is not loaded"
                continue
            try:
                need = predictor.frames_needed(model, None if self.period is None
                                               else self.period * self.model_fps / self.fps)
            except Exception as exc:
                self.failed[model] = f"{model}: {exc}; {self.period_error}".rstrip("; ")
                continue
            self.need[model] = int(np.ceil((need - 1) * self.fps / self.model_fps - 1e-9))
            self.baked[model] = np.full((f, self.frames, len(CANONICAL_PARENTS), 3), np.nan,
                                        dtype=np.float32)

    def index(self, frame):
        """Index of scene frame ``frame`` in the action, or None outside it."""
        i = int(frame) - self.first
        return i if 0 <= i < len(self.positions) else None

    def first_predictable(self, model):
        """Smallest index with enough history for ``model``."""
        return self.need[model]

    def prediction(self, predictor, model, i):
        """World poses (T, J, 3) predicted from index ``i``, or None (too little history)."""
        if model not in self.baked or i < self.need[model]:
            return None
        cached = self.baked[model][i]
        if not np.isnan(cached[0, 0, 0]):
            return cached
        lo = max(0, i - self.need[model] - 2)
        try:
            out = predictor.predict(self.positions[lo:i + 1], self.fps, model,
                                    period=self.period, frames=self.frames, up_axis=2,
                                    unit_to_mm=self.unit_to_mm)
        except Exception as exc:                       # PredictError, HistoryError
            self.failed[model] = str(exc)
            return None
        self.baked[model][i] = out.positions
        return self.baked[model][i]

    def bake(self, predictor, model, progress=None, chunk=256):
        """Predict every frame with enough history in batches of ``chunk``."""
        if model not in self.baked:
            return 0
        todo = np.arange(self.need[model], len(self.positions))
        todo = todo[np.isnan(self.baked[model][todo, 0, 0, 0])]
        for n, start in enumerate(range(0, len(todo), chunk)):
            at = todo[start:start + chunk]
            at_used, out = predictor.predict_action(
                self.positions, self.fps, model, at=at, period=self.period, frames=self.frames,
                up_axis=2, unit_to_mm=self.unit_to_mm)
            self.baked[model][at_used] = out.positions
            if progress is not None:
                progress(min(len(todo), start + chunk) / max(len(todo), 1))
        return len(todo)

    def baked_fraction(self, model):
        if model not in self.baked:
            return 0.0
        b = self.baked[model][self.need[model]:, 0, 0, 0]
        return float(np.mean(~np.isnan(b))) if len(b) else 0.0


_cache = {}
_state = {"frame": None, "errors": {}, "messages": {}, "offsets": [], "unit": "mm",
          "rendering": False}


def data_key(obj, action):
    """Cache key: armature, action, its frame range, and the armature's world matrix."""
    m = tuple(round(v, 6) for row in obj.matrix_world for v in row)
    return (obj.name, action.name, tuple(action.frame_range), m)


def invalidate(action_name=None):
    """Drop cached data (of one action, or everything)."""
    for key in [k for k in _cache if action_name is None or k[1] == action_name]:
        del _cache[key]


def action_data(obj, action, predictor):
    """The cached :class:`ActionData` of ``obj``'s ``action`` (built on first use)."""
    key = data_key(obj, action)
    data = _cache.get(key)
    if data is None:
        for old in [k for k in _cache if k[0] == key[0]]:     # one action per armature
            del _cache[old]
        data = _cache[key] = ActionData(obj, action, predictor)
    return data


def target(scene):
    """``(armature, action)`` the ghosts of ``scene`` follow; raises AnimIOError."""
    return anim_io.armature_action(scene.deftnet.ghosts.armature)


def rows(settings):
    """Ghost rows shown with ``settings``: enabled models, then the truth."""
    out = [m for m in MODELS if getattr(settings, f"show_{m}")]
    if settings.show_ground_truth:
        out.append(TRUTH)
    return out


def future_poses(scene, frame=None):
    """The interface ghosts and tests share: ``{row: (offsets (K,), poses (K, J, 3) world or
    None)}`` for ``frame`` (default: the current frame), with rows from the settings; also
    stores the MPJPE readout. Raises GhostError / MappingError / AnimIOError."""
    settings = scene.deftnet.ghosts
    obj, action = target(scene)
    predictor = get_predictor(_threads())
    data = action_data(obj, action, predictor)
    offsets = preview.ghost_offsets(min(settings.horizon, data.frames), settings.spacing)
    frame = scene.frame_current if frame is None else frame
    i = data.index(frame)
    result, messages = {}, {}
    truth = None
    if i is not None:
        t = preview.offsets_to_source(i, offsets, data.fps, data.model_fps)
        values, valid = preview.sample_frames(data.positions, t)
        truth = np.where(valid[:, None, None], values, np.nan)
    for row in rows(settings):
        poses = None
        if i is None:
            messages[row] = f"frame {frame} is outside the action"
        elif row == TRUTH:
            poses = truth
            if np.isnan(truth).all():
                messages[row] = "no real future after the action's end"
        elif row in data.failed:
            messages[row] = data.failed[row]
        elif i < data.first_predictable(row):
            messages[row] = (f"needs {data.need[row] + 1} frames of history "
                             f"(from frame {data.first + data.need[row]})")
        else:
            fut = data.prediction(predictor, row, i)
            if fut is None:
                messages[row] = data.failed.get(row, "no prediction")
            else:
                poses = fut[offsets - 1].astype(np.float64)
        result[row] = (offsets, poses)
    errors = {}
    if truth is not None:
        for row, (_, poses) in result.items():
            if row != TRUTH and poses is not None:
                errors[row] = preview.mpjpe_per_offset(poses, truth, data.unit_to_mm)
    _state.update(frame=frame, errors=errors, messages=messages, offsets=list(offsets),
                  period=data.period, period_source=data.period_source, data=data)
    return result


def readout():
    """The last update's ``{"frame", "offsets", "errors": {model: mm (K,)}, "messages"}``."""
    return _state


# ---- scene objects --------------------------------------------------------------------------
def collection(scene, create=True):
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


def ghost_objects(scene):
    """``{tag: object}`` of existing ghosts."""
    return _tagged_objects(scene, TAG)


def _tag(row, offset):
    return f"{row}:{int(offset)}"


def _row_color(settings, row):
    return tuple(getattr(settings, f"color_{row}"))


def _new_ghost(coll, row, offset):
    name = f"Ghost {ROW_LABELS[row]} +{int(offset):02d}"
    mesh = bpy.data.meshes.new(name)
    n, edges, faces = TOPOLOGY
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


def label_objects(scene):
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


def sync_objects(scene):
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


def update(scene):
    """Move every ghost of ``scene`` to the current frame's poses (vertices in place)."""
    settings = scene.deftnet.ghosts
    objects = ghost_objects(scene)
    try:
        poses = future_poses(scene)
    except Exception as exc:                           # never raise out of a handler
        _state.update(errors={}, messages={"all": str(exc)})
        for obj in objects.values():
            _set_hidden(obj, True)
        return False
    data = _state["data"]
    radius = settings.thickness * data.height
    i = data.index(scene.frame_current)
    left = preview.lateral_axis(data.positions[i], CANONICAL_JOINTS) if i is not None else 0.0
    labels = label_objects(scene)
    for row, (offsets, figure) in poses.items():
        label = labels.get(row)
        verts = None
        if figure is not None:
            shift = settings.spread * data.height * ROW_SIDE[row] * left
            verts = preview.stick_vertices(np.nan_to_num(figure) + shift, CANONICAL_PARENTS,
                                           radius, sides=SIDES)
        for n, k in enumerate(offsets):
            obj = objects.get(_tag(row, k))
            if obj is None:
                continue
            if verts is None or np.isnan(figure[n, 0, 0]):
                _set_hidden(obj, True)
                continue
            _set_hidden(obj, False)
            mesh = obj.data
            mesh.vertices.foreach_set("co", verts[n].astype(np.float32).ravel())
            mesh.update()
        if label is not None:
            shown = [n for n in range(len(offsets)) if verts is not None
                     and not np.isnan(figure[n, 0, 0])]
            _set_hidden(label, not shown)
            if shown:
                _place_label(label, verts[shown[-1]][_HEAD], left, data.height)
    _tag_redraw()
    return True


_HEAD = CANONICAL_JOINTS.index("head")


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


def show(scene, obj):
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


def clear(scene):
    """Remove every ghost object, its mesh and material, and the collection."""
    settings = scene.deftnet.ghosts
    settings.enabled = False
    coll = collection(scene, create=False)
    if coll is not None:
        for obj in list(coll.objects):
            _remove_object(obj)
        bpy.data.collections.remove(coll)
    _state.update(frame=None, errors={}, messages={})


def bake(scene, obj=None, progress=None):
    """Predict the whole action of ``obj`` (default: the ghosts' armature) for every enabled
    model into the cache; returns the number of predictions made."""
    settings = scene.deftnet.ghosts
    obj, action = target(scene) if obj is None else anim_io.armature_action(obj)
    predictor = get_predictor(_threads())
    data = action_data(obj, action, predictor)
    models = [m for m in MODELS if getattr(settings, f"show_{m}") and m in data.baked]
    done = 0
    for n, model in enumerate(models):
        step = (lambda f, n=n: progress((n + f) / len(models))) if progress else None
        done += data.bake(predictor, model, step)
    return done


def settings_changed(scene):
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
    return not _state.get("rendering") or bpy.app.background or scene.render.use_lock_interface


@persistent
def _on_frame_change(scene, depsgraph=None):
    try:
        if scene.deftnet.ghosts.enabled and _edits_are_safe(scene):
            update(scene)                              # never break playback: errors are shown
    except (DeftNetError, ReferenceError, RuntimeError, AttributeError) as exc:
        _state.update(errors={}, messages={"all": f"ghosts not updated: {exc}"})


@persistent
def _on_render_start(*_args):
    _state["rendering"] = True


@persistent
def _on_render_end(scene, *_args):
    _state["rendering"] = False
    _on_frame_change(scene)


@persistent
def _on_load(*_args):
    invalidate()
    _state.update(frame=None, errors={}, messages={})
    scene = bpy.context.scene
    if scene is not None and scene.deftnet.ghosts.enabled and ghost_objects(scene):
        update(scene)


@persistent
def _on_undo_redo(*_args):
    invalidate()
    scene = bpy.context.scene
    if scene is not None and scene.deftnet.ghosts.enabled and ghost_objects(scene):
        update(scene)


@persistent
def _on_depsgraph_update(scene, depsgraph=None):
    if depsgraph is None or not _cache:
        return
    for upd in depsgraph.updates:
        if isinstance(upd.id, bpy.types.Action):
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


def remove_handlers():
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
    invalidate()
    _predictor.update(instance=None, threads=None)
