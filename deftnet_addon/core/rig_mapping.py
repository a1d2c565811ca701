"""The 19 canonical joints of any humanoid rig, found from its structure with names as evidence.

Input: bone names, parent indices and head/tail positions of one pose in armature space
(the rest pose; for BVH skeletons, whose OFFSETs need not form a pose, a frame of motion).

1. *Ignore extras*: twist, finger, face, IK/pole/control and end bones (by name, see
   :mod:`.rig_names`; with ``DEF-`` bones present only those; non-deforming bones when the
   deform flags are known), and leaf bones floating far from their parent (IK targets,
   poles). Each remaining bone's parent is its nearest kept ancestor.
2. *Limb ends*: at every branching bone, single leaf bones and child subtrees reaching less
   than 12 % of the rig's size (fingers, face, toes, heels) are collapsed; a biped then has
   exactly five ends.
3. *Topology*: the ends whose common ancestor holds three of them are the upper body (arms
   and head); the other two are the legs. Of the upper three, the head continues the
   hips->chest direction.
4. *Axes*: up = hips -> head; forward = across the two hip joints, signed by where the toes
   point from the ankles; left = up x forward. Left/right chains are told apart by that axis; side tokens in
   the names decide when they are unanimous.
5. *Joints on chains*: ankle = where the leg turns sharply into a shorter foot, toe = the
   next bone;
   hip and knee, shoulder and elbow = the split whose bone lengths fit a human limb
   (clavicles and hip-offset bones are skipped); hips = the legs' common ancestor, chest =
   the upper body's, spine = the first bone above the body root towards the chest, neck =
   the first bone above the chest, head = the end of that chain.
6. *Names as evidence*: a joint whose bone name confirms it gets confidence 1.0, a joint found
   by structure alone 0.8; when exactly one other candidate of the same chain carries the
   joint's name, it wins (0.6). Joints filled without structural support are *guessed*.
"""
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .motion import Motion, joint_positions
from .rig_names import name_info
from .skeleton import CANONICAL_JOINTS, MappingError

MINOR_REACH = 0.12           # child subtrees shorter than this (x rig size) are collapsed
FLOATING = 0.2               # a leaf bone this far (x rig size) from its parent is a control
ARM_RATIO, LEG_RATIO = 1.15, 1.0          # upper / lower limb segment length of a human
CONFIRMED, STRUCTURAL, RENAMED, GUESSED = 1.0, 0.8, 0.6, 0.3


@dataclass
class RigMapping:
    """A mapping of the canonical joints to bones.

    bones, confidence (0..1), guessed: per canonical joint; overall: 'high', 'medium' or
    'low'; up, forward, left: the rig's axes in armature space; notes: what was decided.
    """
    bones: dict
    confidence: dict
    guessed: dict
    overall: str
    up: np.ndarray = None
    forward: np.ndarray = None
    left: np.ndarray = None
    notes: list = field(default_factory=list)


class _Tree:
    """The kept bones as a tree: parent, children, points, names."""

    def __init__(self, names, parents, heads, tails, deform=None):
        self.names = list(names)
        self.info = [name_info(n) for n in self.names]
        self.heads = np.asarray(heads, dtype=np.float64).reshape(-1, 3)
        self.tails = self.heads if tails is None else np.asarray(tails, np.float64).reshape(-1, 3)
        parents = np.asarray(parents, dtype=np.int64)
        pts = np.concatenate((self.heads, self.tails))
        self.size = float(np.max(np.ptp(pts, axis=0))) if len(pts) else 0.0
        keep = np.array([not i.extra for i in self.info], dtype=bool)
        prefixed = np.array([n.upper().startswith("DEF-") for n in self.names])
        if prefixed.sum() >= 10:
            keep &= prefixed
        if deform is not None and np.sum(keep & np.asarray(deform, bool)) >= len(CANONICAL_JOINTS):
            keep &= np.asarray(deform, bool)
        self.parent = self._reduced(parents, keep)
        self._drop_floating(keep)
        self.keep = keep
        self.children = [[] for _ in self.names]
        for b in np.flatnonzero(keep):
            if self.parent[b] >= 0:
                self.children[self.parent[b]].append(int(b))

    def body_size(self, root):
        """Size of the rig below its single-child top bones (a far root does not count)."""
        while len(self.children[root]) == 1:
            root = self.children[root][0]
        idx = self.subtree(root)
        pts = np.concatenate((self.heads[idx], self.tails[idx]))
        self.size = float(np.max(np.ptp(pts, axis=0)))

    @staticmethod
    def _reduced(parents, keep):
        out = np.full(len(parents), -1, dtype=np.int64)
        for b in range(len(parents)):
            p = parents[b]
            seen = 0
            while p >= 0 and not keep[p] and seen < len(parents):
                p, seen = parents[p], seen + 1
            out[b] = p if p >= 0 and keep[p] else -1
        return out

    def _drop_floating(self, keep):
        has_child = np.zeros(len(keep), dtype=bool)
        has_child[self.parent[(self.parent >= 0) & keep]] = True
        for b in np.flatnonzero(keep & ~has_child & (self.parent >= 0)):
            p = self.parent[b]
            gap = min(np.linalg.norm(self.heads[b] - self.heads[p]),
                      np.linalg.norm(self.heads[b] - self.tails[p]))
            if gap > FLOATING * self.size:
                keep[b] = False

    def subtree(self, b):
        """Indices of ``b`` and its kept descendants."""
        out, stack = [], [b]
        while stack:
            x = stack.pop()
            out.append(x)
            stack.extend(self.children[x])
        return out

    def reach(self, origin, b):
        """Farthest head or tail of ``b``'s subtree from point ``origin``."""
        idx = self.subtree(b)
        pts = np.concatenate((self.heads[idx], self.tails[idx]))
        return float(np.max(np.linalg.norm(pts - origin, axis=1)))

    def path_up(self, b):
        """``b`` and its ancestors, ``b`` first."""
        out = []
        while b >= 0:
            out.append(b)
            b = self.parent[b]
        return out

    def lca(self, bones):
        """Deepest common ancestor of ``bones``."""
        common = None
        for b in bones:
            up = self.path_up(b)
            common = up if common is None else [x for x in up if x in set(common)]
        return common[0]


def _major_children(tree, b):
    kids = tree.children[b]
    if len(kids) < 2:
        return kids
    limit = MINOR_REACH * tree.size
    return [c for c in kids if tree.children[c] and tree.reach(tree.heads[b], c) >= limit]


def _ends(tree, root):
    """Collapsed-tree ends below ``root``."""
    ends, stack = [], [root]
    while stack:
        b = stack.pop()
        major = _major_children(tree, b)
        if not major:
            ends.append(b)
        stack.extend(major)
    return ends


def _main_root(tree):
    roots = [b for b in np.flatnonzero(tree.keep) if tree.parent[b] < 0]
    if not roots:
        raise MappingError("rig cannot be mapped: it has no bones besides extra/control bones")
    return max(roots, key=lambda r: len(tree.subtree(r)))


def _split_body(tree, ends):
    """(leg ends, upper-body ends) from the topology of the five ends."""
    top = tree.lca(ends)
    groups = {}
    for e in ends:
        below = next(x for x in tree.path_up(e) if tree.parent[x] == top) if e != top else e
        groups.setdefault(below, []).append(e)
    upper = [g for g in groups.values() if len(g) == 3]
    if len(upper) != 1:
        raise MappingError(_describe(tree, ends, "no chest branch holding two arms and a head"))
    legs = [e for e in ends if e not in upper[0]]
    return legs, upper[0]


def _describe(tree, ends, missing):
    chains = ", ".join(f"{tree.names[e]!r}" for e in sorted(ends))
    return (f"rig is not a biped: found {len(ends)} limb chain end(s) ({chains}); "
            f"missing {missing}")


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else v * 0.0


def _chain(tree, top, end, to_leaf=False, most_children=2):
    """Bones from below ``top`` down to ``end`` (``to_leaf``: then on through the best child,
    a toe by name first, to a leaf, past bones with at most ``most_children`` children)."""
    path = tree.path_up(end)
    chain = path[:path.index(top)][::-1]
    while to_leaf and 0 < len(tree.children[chain[-1]]) <= most_children:
        kids = tree.children[chain[-1]]
        named = [c for c in kids if tree.info[c].role == "toe"]
        best = named[0] if len(named) == 1 else max(
            kids, key=lambda c: tree.reach(tree.heads[chain[-1]], c))
        chain.append(best)
    return chain


def _points(tree, chain):
    """Joint points of a chain: each bone's head, then the last bone's tail."""
    return np.concatenate((tree.heads[chain], tree.tails[chain[-1:]]))


def _limb_split(pts, i_end, ratio, coverage):
    """``(score, (i, j))``: the upper limb pts[i]->pts[j] and lower pts[j]->pts[i_end] most
    like a human limb (length ratio, first bone along the limb, a straight rest limb, and
    with weight ``coverage`` as much of the chain as possible: not a twist segment)."""
    best, pick = np.inf, None
    span = max(float(np.linalg.norm(pts[i_end] - pts[0])), 1e-12)
    for i in range(i_end - 1):
        for j in range(i + 1, i_end):
            upper, lower = pts[j] - pts[i], pts[i_end] - pts[j]
            lu, ll = np.linalg.norm(upper), np.linalg.norm(lower)
            first = pts[i + 1] - pts[i]
            if lu < 1e-9 or ll < 1e-9 or np.linalg.norm(first) < 1e-9:
                continue
            score = (abs(np.log(lu / ll) - np.log(ratio))
                     + 2.0 * (1.0 - float(_unit(first) @ _unit(upper)))
                     + 0.5 * (1.0 - float(_unit(upper) @ _unit(lower)))
                     + coverage * max(0.0, 1.0 - (lu + ll) / span))
            if score < best:
                best, pick = score, (i, j)
    return best, pick


class _Builder:
    """Accumulates the per-joint decisions of one mapping."""

    def __init__(self, tree):
        self.tree, self.bones, self.conf, self.guessed, self.notes = tree, {}, {}, {}, []

    def set(self, joint, pick, candidates=(), guessed=False):
        """Record ``pick`` for ``joint``, or the one other candidate named like the joint."""
        role, _, side = joint.rpartition("_") if joint[-2:] in ("_l", "_r") else (joint, "", None)
        info = self.tree.info

        def named(b):
            return info[b].role == role and (side is None or info[b].side == side)
        conf = GUESSED if guessed else STRUCTURAL
        if named(pick):
            conf = CONFIRMED
        else:
            others = [c for c in candidates if c != pick and named(c)]
            if len(others) == 1:
                self.notes.append(f"{joint}: name {self.tree.names[others[0]]!r} preferred over "
                                  f"structure's {self.tree.names[pick]!r}")
                pick, conf = others[0], RENAMED
        self.bones[joint] = int(pick)
        self.conf[joint] = conf
        self.guessed[joint] = bool(guessed)


def _name_side(tree, chain):
    sides = {tree.info[b].side for b in chain} - {None}
    return sides.pop() if len(sides) == 1 else None


def _sides(tree, chains, values, label, notes, clear):
    """Order two chains (left, right) by the geometric ``values`` (larger: left), unless the
    names of both say the opposite unanimously. Returns ``(left chain, sure)``: not sure when
    names contradict a clear geometry, or geometry alone cannot tell."""
    by_geometry = (0, 1) if values[0] > values[1] else (1, 0)
    named = [_name_side(tree, c) for c in chains]
    if set(named) == {"l", "r"}:
        by_name = (0, 1) if named[0] == "l" else (1, 0)
        if by_name != by_geometry:
            notes.append(f"{label}: side names disagree with the rig's geometry; names used")
        return chains[by_name[0]], by_name == by_geometry or not clear
    return chains[by_geometry[0]], clear and abs(values[0] - values[1]) > 1e-6


def _facing(tree, legs_found, up):
    """Forward axis: across the two hip joints, signed by where the toes point; and how
    clearly the toes say so (0..1)."""
    across = tree.heads[legs_found[0][1][0]] - tree.heads[legs_found[1][1][0]]
    across = across - (across @ up) * up
    toes = sum(toe_at - ankle_at for _, _, ankle_at, toe_at in legs_found)
    toes = toes - (toes @ up) * up
    forward = _unit(np.cross(across, up))
    along = float(toes @ forward)
    strength = abs(along) / max(float(np.linalg.norm(toes)), 1e-12)
    return (forward if along >= 0.0 else -forward), strength


def map_rig(names: Sequence[str], parents: ArrayLike, heads: ArrayLike,
            tails: ArrayLike | None = None, deform: ArrayLike | None = None) -> RigMapping:
    """Map the canonical joints onto a rig (see the module docstring).

    names (B), parents (B,) with -1 for roots, heads/tails (B, 3) of one pose in armature
    space (tails default to the heads); deform (B,) bool: the deforming bones, when known
    (controls and mechanism bones do not deform). Raises :class:`~.skeleton.MappingError`
    with what was
    found and what is missing when the rig is not a biped.
    """
    tree = _Tree(names, parents, heads, tails, deform)
    root = _main_root(tree)
    tree.body_size(root)
    ends = _ends(tree, root)
    if len(ends) != 5:
        missing = "branches (legs, arms, head)" if len(ends) < 2 else (
            "two legs, two arms and a head (five chain ends)")
        raise MappingError(_describe(tree, ends, missing))
    legs, upper = _split_body(tree, ends)
    out = _Builder(tree)
    hips, chest = tree.lca(legs), tree.lca(upper)
    body = tree.lca(ends)
    hips_at, chest_at = tree.heads[hips], tree.heads[chest]
    spine_dir = _unit(chest_at - hips_at)
    head_end = max(upper, key=lambda e: float(_unit(tree.heads[e] - chest_at) @ spine_dir))
    arms = [e for e in upper if e != head_end]
    head_chain = _chain(tree, chest, head_end)
    up = _unit(tree.heads[head_chain[-1]] - hips_at)
    legs_found = [_leg(tree, hips, e) for e in legs]
    for (_, _, ankle_at, _), e in zip(legs_found, legs):
        if float(_unit(ankle_at - hips_at) @ up) > -0.5:
            raise MappingError(_describe(tree, ends, "legs hanging below the hips (the limbs "
                                         "found lie beside the body: a quadruped?)"))
    forward, strength = _facing(tree, legs_found, up)
    left = np.cross(up, forward)
    _set_centre(tree, out, body, hips, chest, head_chain)
    clear = strength >= 0.5
    _set_legs(tree, out, legs_found, hips_at, left, clear)
    _set_arms(tree, out, chest, arms, chest_at, left, clear)
    return _result(tree, out, up, forward, left)


def _leg(tree, hips, end):
    """``(chain, (hip, knee, ankle, toe) bones, ankle point, toe point)`` of one leg: the
    ankle is where the chain turns most sharply into a shorter foot, with a toe bone after."""
    chain = _chain(tree, hips, end, to_leaf=True, most_children=len(tree.names))
    pts = _points(tree, chain)
    best, pick = np.inf, None
    for k in range(2, len(chain) - 1):
        score, split = _limb_split(pts, k, LEG_RATIO, 1.0)
        if split is None:
            continue
        shin, foot = pts[k] - pts[split[1]], pts[k + 1] - pts[k]
        if np.linalg.norm(foot) < 1e-9:
            continue
        turn = np.linalg.norm(np.cross(_unit(shin), _unit(foot)))
        score += (1.0 - turn) + 2.0 * max(0.0, np.linalg.norm(foot) / np.linalg.norm(shin) - 0.6)
        if score < best:
            best, pick = score, (split[0], split[1], k)
    if pick is None:
        raise MappingError(f"leg ending at bone {tree.names[end]!r} has no foot turning into a "
                           "toe bone; missing ankle/toe")
    i, j, k = pick
    return chain, (chain[i], chain[j], chain[k], chain[k + 1]), pts[k], pts[k + 1]


def _arm(tree, chest, end):
    """``(chain, (shoulder, elbow, wrist) bones)`` of one arm (on past the end into a hand
    that only a twist bone hid, not into fingers)."""
    chain = _chain(tree, chest, end, to_leaf=True)
    pts = _points(tree, chain)
    best, pick = np.inf, None
    for w in range(2, len(chain)):
        score, split = _limb_split(pts, w, ARM_RATIO, 0.3)
        score += 0.15 * (len(chain) - 1 - w)
        if split is not None and score < best:
            best, pick = score, (chain[split[0]], chain[split[1]], chain[w])
    if pick is None:
        raise MappingError(f"arm ending at bone {tree.names[end]!r} has fewer than three bones; "
                           "missing shoulder/elbow/wrist")
    return chain, pick


def _set_centre(tree, out, body, hips, chest, head_chain):
    out.set("hips", hips, tree.path_up(hips))
    path = tree.path_up(chest)
    spine_path = (path[:path.index(body)] if body in path else path)[::-1]
    between = [b for b in spine_path[:-1] if b != hips]
    if between:
        out.set("spine", between[0], between)
    else:
        out.notes.append("spine: no bone between the hips and the chest; the chest is used")
        out.set("spine", chest, guessed=True)
    out.set("chest", chest, spine_path)
    if len(head_chain) >= 2:
        out.set("neck", head_chain[0], head_chain[:-1])
    else:
        out.notes.append("neck: no bone between the chest and the head; the head is used")
        out.set("neck", head_chain[0], guessed=True)
    out.set("head", head_chain[-1], head_chain)


def _set_legs(tree, out, legs_found, hips_at, left, clear):
    values = [float((tree.heads[b[0]] - hips_at) @ left) for _, b, _, _ in legs_found]
    chains = [c for c, _, _, _ in legs_found]
    l_chain, sure = _sides(tree, chains, values, "legs", out.notes, clear)
    for chain, bones, _, _ in legs_found:
        side = "l" if chain is l_chain else "r"
        for role, bone in zip(("hip", "knee", "ankle", "toe"), bones):
            out.set(f"{role}_{side}", bone, chain, guessed=not sure)


def _set_arms(tree, out, chest, arm_ends, chest_at, left, clear):
    found = [_arm(tree, chest, e) for e in arm_ends]
    values = [float((tree.heads[b[0]] - chest_at) @ left) for _, b in found]
    chains = [c for c, _ in found]
    l_chain, sure = _sides(tree, chains, values, "arms", out.notes, clear)
    for chain, bones in found:
        side = "l" if chain is l_chain else "r"
        for role, bone in zip(("shoulder", "elbow", "wrist"), bones):
            out.set(f"{role}_{side}", bone, chain, guessed=not sure)


def _result(tree, out, up, forward, left):
    bones = {j: tree.names[out.bones[j]] for j in CANONICAL_JOINTS}
    if len(set(bones.values())) < len(bones):
        out.notes.append("some joints share a bone")
    guessed = {j: out.guessed[j] for j in CANONICAL_JOINTS}
    conf = {j: out.conf[j] for j in CANONICAL_JOINTS}
    confirmed = sum(c >= CONFIRMED for c in conf.values())
    if any(guessed.values()):
        overall = "low"
    elif min(conf.values()) >= STRUCTURAL and confirmed >= len(conf) // 2:
        overall = "high"
    else:
        overall = "medium"
    return RigMapping(bones, conf, guessed, overall, up, forward, left, out.notes)


_RANK = {"high": 2, "medium": 1, "low": 0}


def map_poses(names: Sequence[str], parents: ArrayLike,
              poses: Iterable[tuple[ArrayLike, ArrayLike]],
              deform: ArrayLike | None = None) -> RigMapping:
    """The best :func:`map_rig` over several ``(heads, tails)`` poses of one rig (e.g. the rest
    pose and a frame of motion, for BVH skeletons whose OFFSETs are not a standing pose)."""
    best, error = None, None
    for heads, tails in poses:
        try:
            found = map_rig(names, parents, heads, tails, deform)
        except MappingError as exc:
            error = error or exc
            continue
        if best is None or _RANK[found.overall] > _RANK[best.overall]:
            best = found
    if best is None:
        raise error
    return best


def map_motion(motion: Motion) -> RigMapping:
    """Mapping of a :class:`~.motion.Motion`'s skeleton from its rest pose and three of its
    frames (first, middle, last): the most confident of them."""
    rest_heads = motion.rest[:, :3, 3]
    rest_tails = rest_heads + motion.rest[:, :3, 1] * motion.lengths[:, None]
    frames = np.unique(np.linspace(0, motion.num_frames - 1, 3).astype(np.int64))
    heads, tails = joint_positions(motion, frames=frames, tails=True)
    return map_poses(motion.bone_names, motion.parents,
                     [(rest_heads, rest_tails)] + list(zip(heads, tails)))
