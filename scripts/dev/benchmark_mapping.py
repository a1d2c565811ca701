"""Benchmark rig mapping from structure (a timing script, not a test; numpy only).

    python scripts/dev/benchmark_mapping.py [--bones 200] [--repeat 20]

Prints, on one core (process pinned to one CPU, BLAS threads 1), the time to map a
``--bones``-bone Mixamo-style rig (the zoo's rig padded with finger-like extra bones) with
:func:`core.rig_mapping.map_rig` (best and median of ``--repeat`` runs, wall clock and CPU),
then the accuracy over the generated zoo: named conventions and the same rigs with every bone
renamed ``bone_000``... (joints right, left/right swaps). Target: under 50 ms; the exit
status is 1 when the best wall-clock time is over it.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _timing  # noqa: E402

_timing.pin_to_one_core()                 # before numpy loads its BLAS

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # scripts/
import _repo  # noqa: E402,F401
import rig_zoo  # noqa: E402

from deftnet_addon.core import rig_mapping  # noqa: E402
from deftnet_addon.core.skeleton import CANONICAL_JOINTS  # noqa: E402

TARGET_MS = 50.0


def _time(rig, repeat):
    wall, cpu = [], []
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        found = rig_mapping.map_rig(rig.names, rig.parents, rig.heads, rig.tails, rig.deform)
        wall.append(1000 * (time.perf_counter() - w))
        cpu.append(1000 * (time.process_time() - c))
    return found, np.array(wall), np.array(cpu)


def _accuracy(rigs):
    right = swaps = 0
    for rig in rigs:
        found = rig_mapping.map_rig(rig.names, rig.parents, rig.heads, rig.tails, rig.deform)
        right += sum(found.bones[j] == rig.truth[j] for j in CANONICAL_JOINTS)
        swaps += sum(found.bones[j] == rig.truth[j[:-1] + ("r" if j[-1] == "l" else "l")]
                     for j in CANONICAL_JOINTS if j[-2:] in ("_l", "_r"))
    return right, len(rigs) * len(CANONICAL_JOINTS), swaps


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bones", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args(argv)
    rig = rig_zoo.big_rig(args.bones)
    found, wall, cpu = _time(rig, args.repeat)
    ok = found.bones == rig.truth
    print(f"map_rig, {len(rig.names)} bones: best {wall.min():.1f} ms, median "
          f"{np.median(wall):.1f} ms wall ({np.median(cpu):.1f} ms CPU) over {args.repeat} runs; "
          f"all 19 joints {'right' if ok else 'WRONG'}; target < {TARGET_MS:g} ms")
    named = [rig_zoo.zoo_rig(s) for s in rig_zoo.CONVENTIONS]
    for label, rigs in (("named", named),
                        ("anonymised", [rig_zoo.anonymised(r, seed=len(r.name)) for r in named])):
        right, total, swaps = _accuracy(rigs)
        print(f"zoo, {len(rigs)} {label} rigs: {right}/{total} joints right "
              f"({100 * right / total:.1f} %), {swaps} left/right swaps")
    return 0 if wall.min() < TARGET_MS and ok else 1


if __name__ == "__main__":
    sys.exit(main())
