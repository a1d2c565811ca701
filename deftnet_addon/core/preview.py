"""Pure helpers of the previews (viewport ghosts and comparison grids).

Stick-figure geometry is assembled here in numpy, so the Blender layer only copies vertex
arrays into meshes (``foreach_set``). A stick figure of ``J`` joints has this vertex layout:

* ``[0, J)``: the joint positions themselves (loose vertices joined by one edge per bone, so
  the exact joint positions can be read back from the mesh),
* ``[J, J + 2*S*B)``: a tube of ``S`` sides around every bone (``B`` bones, ring at the parent
  joint then ring at the child joint),
* ``[J + 2*S*B, J + 2*S*B + 6*J)``: an octahedron around every joint.

Only the tubes and octahedra have faces, so only they render.
"""
import numpy as np

from .metrics import mpjpe_per_window

UNITS_TO_MM = {"m": 1000.0, "dm": 100.0, "cm": 10.0, "mm": 1.0, "in": 25.4, "ft": 304.8}
HUMAN_HEIGHT_MM = 1650.0
ROW_COLORS = {"deftnet": (0.1, 0.45, 1.0), "histrep": (1.0, 0.45, 0.05),
              "ground_truth": (0.15, 0.75, 0.2)}          # ghosts' and grids' default colours

_OCTA_DIRS = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)],
                      dtype=np.float64)
_OCTA_FACES = ((0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4),
               (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5))


def bones_of(parents):
    """(B, 2) (parent, child) joint index pairs of a parent list (-1 marks roots)."""
    return np.array([(p, c) for c, p in enumerate(parents) if p >= 0], dtype=np.int64).reshape(-1, 2)


def stick_topology(parents, sides=4):
    """``(vertex_count, edges, faces)`` of the stick figure of a skeleton (see module doc).

    edges: list of (a, b) vertex pairs (one per bone between the joint vertices);
    faces: list of vertex index tuples (tube quads, octahedron triangles).
    """
    j = len(parents)
    bones = bones_of(parents)
    edges = [tuple(map(int, b)) for b in bones]
    faces = []
    base = j
    for _ in range(len(bones)):
        for k in range(sides):
            k1 = (k + 1) % sides
            faces.append((base + k, base + k1, base + sides + k1, base + sides + k))
        base += 2 * sides
    for _ in range(j):
        faces.extend(tuple(base + i for i in f) for f in _OCTA_FACES)
        base += 6
    return base, edges, faces


def stick_vertices(joints, parents, radius, joint_radius=None, sides=4):
    """Vertex positions (..., V, 3) of stick figures of ``joints`` (..., J, 3).

    radius: tube radius (scalar, world units); joint_radius: octahedron radius (default
    1.6 x radius). Batched over any leading axes; float64.
    """
    p = np.asarray(joints, dtype=np.float64)
    lead = p.shape[:-2]
    bones = bones_of(parents)
    head, tail = p[..., bones[:, 0], :], p[..., bones[:, 1], :]
    d = tail - head
    length = np.linalg.norm(d, axis=-1, keepdims=True)
    dn = d / np.maximum(length, 1e-12)
    ref = np.where(np.abs(dn[..., 2:3]) > 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    u = np.cross(dn, ref)
    u /= np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), 1e-12)
    v = np.cross(dn, u)
    theta = 2.0 * np.pi * np.arange(sides) / sides
    ring = (np.cos(theta)[:, None] * u[..., None, :] + np.sin(theta)[:, None] * v[..., None, :])
    ring = ring * float(radius)                                        # (..., B, S, 3)
    tubes = np.concatenate((head[..., None, :] + ring, tail[..., None, :] + ring), axis=-2)
    jr = float(joint_radius if joint_radius is not None else 1.6 * radius)
    octa = p[..., :, None, :] + jr * _OCTA_DIRS                         # (..., J, 6, 3)
    return np.concatenate((p, tubes.reshape(lead + (-1, 3)), octa.reshape(lead + (-1, 3))),
                          axis=-2)


def fade_colors(rgb, count, fade=0.6):
    """RGBA (count, 4) for ghosts at increasing offsets: later ones lighter and more transparent.

    fade 0 keeps every ghost at ``rgb``; fade 1 takes the last one most of the way to white
    and to alpha 0.65.
    """
    rgb = np.clip(np.asarray(rgb, dtype=np.float64)[:3], 0.0, 1.0)
    t = np.linspace(0.0, 1.0, count) if count > 1 else np.zeros(1)
    f = float(np.clip(fade, 0.0, 1.0)) * t[:, None]
    out = np.empty((count, 4))
    out[:, :3] = rgb * (1.0 - 0.7 * f) + 0.7 * f
    out[:, 3] = 1.0 - 0.35 * f[:, 0]
    return out


def lateral_axis(pose, joint_names, up_axis=2):
    """Unit horizontal vector (3,) pointing to the figure's left in a pose (J, 3): hips and
    shoulders, left minus right, with the vertical part removed (any up axis)."""
    idx = {n: i for i, n in enumerate(joint_names)}
    p = np.asarray(pose, dtype=np.float64)
    across = p[idx["hip_l"]] - p[idx["hip_r"]] + p[idx["shoulder_l"]] - p[idx["shoulder_r"]]
    across[up_axis] = 0.0
    n = np.linalg.norm(across)
    if n < 1e-12:
        out = np.zeros(3)
        out[(up_axis + 1) % 3] = 1.0
        return out
    return across / n


def ghost_offsets(horizon, spacing):
    """Future offsets in model frames shown as ghosts: spacing, 2*spacing, ... <= horizon."""
    horizon, spacing = int(horizon), max(1, int(spacing))
    if horizon < 1:
        return np.zeros(0, dtype=np.int64)
    return np.arange(spacing, horizon + 1, spacing, dtype=np.int64)


def sample_frames(positions, t):
    """Linear interpolation of (F, ...) samples at fractional indices ``t`` (N,).

    Returns ``(values (N, ...), valid (N,) bool)``; ``valid`` is False outside [0, F-1]
    (those values are clamped to the ends).
    """
    positions = np.asarray(positions, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    f = positions.shape[0]
    valid = (t >= -1e-6) & (t <= f - 1 + 1e-6)
    s = np.clip(t, 0.0, f - 1)
    lo = np.floor(s).astype(np.int64)
    hi = np.minimum(lo + 1, f - 1)
    w = (s - lo).reshape((-1,) + (1,) * (positions.ndim - 1))
    return positions[lo] * (1.0 - w) + positions[hi] * w, valid


def offsets_to_source(index, offsets, source_fps, model_fps):
    """Fractional source-frame indices of model-frame ``offsets`` after source index ``index``."""
    return index + np.asarray(offsets, dtype=np.float64) * float(source_fps) / float(model_fps)


def mpjpe_per_offset(pred, truth, unit_to_mm=1000.0):
    """MPJPE in millimetres (T,) of predicted poses (T, J, 3) against the truth (T, J, 3)."""
    return mpjpe_per_window(np.asarray(pred)[None], np.asarray(truth)[None])[0] * unit_to_mm


def figure_height(positions, up_axis=2):
    """Median standing height of canonical-joint poses (F, J, 3): head minus lowest joint."""
    p = np.asarray(positions, dtype=np.float64)
    up = p[..., up_axis]
    return float(np.median(up.max(axis=-1) - up.min(axis=-1)))


def guess_unit_to_mm(positions, up_axis=2):
    """Millimetres per world unit of a human figure: the unit (m, cm, inch, ...) that makes
    its height closest to a person's. BVH files imported at scale 1 are often centimetres."""
    h = figure_height(positions, up_axis)
    if not np.isfinite(h) or h <= 0:
        return UNITS_TO_MM["m"]
    return min(UNITS_TO_MM.values(), key=lambda u: abs(np.log(h * u / HUMAN_HEIGHT_MM)))
