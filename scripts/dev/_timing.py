"""What the benchmark scripts share: timings on one core.

Call :func:`pin_to_one_core` before numpy (or bpy, which loads numpy) is imported, so that
BLAS starts with one thread.
"""
import os


def pin_to_one_core() -> None:
    """One BLAS/OpenMP thread (unless the environment says otherwise) and this process pinned
    to the first CPU it may run on (where the platform allows)."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    if hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        except OSError:
            pass
