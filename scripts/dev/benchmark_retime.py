"""Benchmark the contact/retime path on a long action (a timing script, not a test).

    python scripts/dev/benchmark_retime.py [--seconds 60] [--fps 120] [--bones 60] [--naming metarig]
    blender --background --python scripts/dev/benchmark_retime.py -- [ARGS]

Builds in memory a walking armature (the sample-rig generator's procedural walk, with extra
hand bones up to ``--bones``) keyed on every frame, then prints the seconds, on one core
(the process is pinned to one CPU and BLAS threads are set to 1), to

1. read world-space joint positions (``anim_io.read_motion`` + numpy FK),
2. detect the right-foot contacts (``pipeline.detect``, which reads the action itself), and
   those of both feet with their confidences (``pipeline.detect_feet``),
3. retime and write the new action (``pipeline.retime``: read, resample, write keys),

each the best of ``--repeat`` runs (wall clock, and the CPU time of that run, which is what
one dedicated core would take on a loaded machine), with a breakdown of step 3.
Target: under 0.5 s each; the exit status is 1 when a wall-clock figure is over it.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _timing  # noqa: E402

_timing.pin_to_one_core()                 # before numpy loads its BLAS

import argparse  # noqa: E402
import time  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # scripts/
import _bpy_env  # noqa: E402
import _package  # noqa: E402

bpy = _bpy_env.start_bpy()
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.join(_bpy_env.ROOT, "sample_rigs"))
import make_sample_rigs as rigs  # noqa: E402

TARGET_S = 0.5


def build(seconds, fps, bones, naming):
    """An armature with ``bones`` bones and a ``seconds`` long walk at ``fps`` (frame 1 on)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    base = len(rigs.joint_table())
    frames = int(round(seconds * fps))
    rng = np.random.default_rng(7)
    lengths, first, tail = [], int(0.3 * fps), int(0.2 * fps)
    while first + sum(lengths) < frames - tail - 1.25 * fps:
        lengths.append(int(round(fps * rng.uniform(1.0, 1.2))))
    tail = frames - (first + sum(lengths))
    spec = dict(file="benchmark", armature="BenchWalker", naming=naming, fps=fps, scale=1.0,
                root=False, action="bench_walk", kind="walk", first=first,
                lengths=tuple(lengths), tail=tail, stride=0.9)
    obj, action, strikes = rigs.make_rig(spec, extra=max(0, bones - base))
    return obj, action, strikes


CPU_TIMES = {}


def best(fn, repeat, label=None):
    """Best wall time of ``repeat`` runs (CPU time of that run kept under ``label``)."""
    times, out = [], None
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        times.append((time.perf_counter() - t0, time.process_time() - c0))
    wall, cpu = min(times)
    if label:
        CPU_TIMES[label] = cpu
    return wall, out


def main(argv=None):
    parser = argparse.ArgumentParser(prog="benchmark_retime.py")
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--fps", type=int, default=120)
    parser.add_argument("--bones", type=int, default=60)
    parser.add_argument("--naming", default="metarig", choices=sorted(rigs.NAMING),
                        help="rig convention (metarig: quaternions; mixamo: Euler + axis-angle)")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(_bpy_env.script_args() if argv is None else argv)

    pkg, where = _package.deftnet()
    anim_io = _package.submodule(pkg, "blender.anim_io")
    markers = _package.submodule(pkg, "blender.markers")
    pipeline = _package.submodule(pkg, "blender.pipeline")
    core_retime = _package.submodule(pkg, "core.retime")

    t0 = time.perf_counter()
    obj, action, strikes = build(args.seconds, args.fps, args.bones, args.naming)
    built = time.perf_counter() - t0
    nb = len(obj.data.bones)
    first, last = anim_io.action_frame_range(action)
    nf = last - first + 1
    ncurves = len(anim_io.action_fcurves(action, obj))
    print(f"Blender {bpy.app.version_string}, using the {where}")
    print(f"action: {nf} frames ({nf / args.fps:.1f} s at {args.fps} fps), {nb} bones, "
          f"{ncurves} F-curves, {ncurves * nf} keys, {len(strikes)} known contacts "
          f"(built in {built:.2f} s)")

    def read():
        motion, _ = anim_io.read_motion(obj, action)
        return anim_io.world_joint_positions(obj, motion)

    t_read, world = best(read, args.repeat, "read")
    assert world.shape == (nf, nb, 3)
    t_detect, found = best(lambda: pipeline.detect(obj, action), args.repeat, "detect")
    t_feet, feet = best(lambda: pipeline.detect_feet(obj, action), args.repeat, "feet")
    err = np.abs(np.array(found[:len(strikes)]) - strikes).max() if len(found) == len(strikes) \
        else None
    markers.set_contacts(action, found)

    made = []

    def retime():
        new, _, result = pipeline.retime(obj, action, "MEDIAN")
        made.append(new)
        return result

    t_retime, result = best(retime, args.repeat, "retime")
    # breakdown of the retime step
    t_rd, (motion, animated) = best(lambda: anim_io.read_motion(obj, action), args.repeat)
    t_core, res = best(lambda: core_retime.retime_motion(motion, found, result.period),
                       args.repeat)
    t_write, _ = best(lambda: made.append(anim_io.write_action(obj, res.motion, animated,
                                                               "bench_write")[0]), args.repeat)
    for a in made:
        bpy.data.actions.remove(a)

    rows = [("read world joint positions (read_motion + FK)", t_read, CPU_TIMES["read"]),
            ("detect contacts (right foot)", t_detect, CPU_TIMES["detect"]),
            ("detect contacts, both feet, with confidence", t_feet, CPU_TIMES["feet"]),
            ("retime and write the new action", t_retime, CPU_TIMES["retime"])]
    print(f"contacts: {len(found)} detected"
          + (f", max |detected - known| = {err} frames" if err is not None else
             f" (known {len(strikes)})")
          + f"; left foot {len(feet['L'].frames)}")
    print(f"retimed: {len(result.contacts) - 1} cycles of P={result.period:g} frames, "
          f"{result.motion.num_frames} output frames")
    width = max(len(r[0]) for r in rows)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"seconds, best of {args.repeat} (wall clock; CPU time of the same run; "
          f"load average {load:.1f} on {os.cpu_count()} CPUs):")
    for label, t, cpu in rows:
        flag = "ok" if t < TARGET_S else f"OVER the {TARGET_S} s target"
        print(f"  {label:<{width}}  {t:7.3f} s  (cpu {cpu:6.3f} s)  {flag}")
    print(f"    of which: read_motion {t_rd:.3f} s, core retime {t_core:.3f} s, "
          f"write_action {t_write:.3f} s")
    return 0 if all(t < TARGET_S for _, t, _ in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
