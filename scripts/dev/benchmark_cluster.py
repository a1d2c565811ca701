"""Benchmark ``batch_retime.py`` serial against ``--ray`` (a timing script, not a test).

    python scripts/dev/benchmark_cluster.py [--inputs 16] [--workers 2] [--noop 2000]
        [--nodes 100 --cores 16 --library 50000]

Runs the batch on ``--inputs`` copies of the sample rigs (distinct names), once in one
process and once on a local Ray cluster of ``--workers`` processes, and prints for each the
wall clock from start to exit and the files per second; then the per-task scheduling
overhead of Ray (``--noop`` no-op tasks on the same local cluster size, submitted at once;
and the round trip of one task at a time), and from these a projection of a library of
``--library`` clips on ``--nodes`` x ``--cores`` workers with what bounds it: the work per
file, the driver's task submission, the bpy boot of every worker, and the storage traffic
(the bytes read and written per file).
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BATCH = os.path.join(ROOT, "scripts", "batch_retime.py")
RIGS = os.path.join(ROOT, "sample_rigs")


def make_inputs(folder: str, n: int) -> list[str]:
    """``n`` copies of the sample rigs under distinct names."""
    rigs = sorted(f for f in os.listdir(RIGS) if f.endswith(".blend"))
    paths = []
    for i in range(n):
        path = os.path.join(folder, f"{i:03d}_{rigs[i % len(rigs)]}")
        shutil.copy(os.path.join(RIGS, rigs[i % len(rigs)]), path)
        paths.append(path)
    return paths


def run_batch(inputs: list[str], out: str, *extra: str) -> tuple[float, float, list]:
    """Wall seconds of one batch run (start to exit), its steady rate in files per second
    (between the first and the last progress line: start-up and bpy boot left out) and its
    report entries."""
    report = out + ".json"
    env = dict(os.environ, BLENDER_USER_RESOURCES=tempfile.mkdtemp(prefix="deftnet_user_"))
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, BATCH, *inputs, "--output-dir", out,
                             "--report", report, *extra], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    stamps, text = [], []
    for line in proc.stdout:
        text.append(line)
        if line.startswith("["):
            stamps.append(time.perf_counter())
    code = proc.wait()
    wall = time.perf_counter() - start
    if code != 0:
        raise SystemExit(f"the batch failed ({code}):\n{''.join(text)}")
    steady = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else float("nan")
    with open(report) as fh:
        return wall, steady, json.load(fh)["results"]


def noop():
    return None


def scheduling_overhead(workers: int, n: int) -> tuple[float, float, float]:
    """``(cluster start s, ms per task when submitted at once, ms round trip of one task)``
    of no-op tasks on a local cluster of ``workers``."""
    import ray
    start = time.perf_counter()
    ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    task = ray.remote(num_cpus=1)(noop)
    ray.get([task.remote() for _ in range(workers * 4)])           # workers started
    boot = time.perf_counter() - start
    try:
        t = time.perf_counter()
        ray.get([task.remote() for _ in range(n)])
        batch_ms = 1000 * (time.perf_counter() - t) / n
        t = time.perf_counter()
        for _ in range(min(n, 200)):
            ray.get(task.remote())
        trip_ms = 1000 * (time.perf_counter() - t) / min(n, 200)
    finally:
        ray.shutdown()
    return boot, batch_ms, trip_ms


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--noop", type=int, default=2000)
    ap.add_argument("--nodes", type=int, default=100)
    ap.add_argument("--cores", type=int, default=16)
    ap.add_argument("--library", type=int, default=50000)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="deftnet_bench_") as tmp:
        inputs = make_inputs(tmp, args.inputs)
        one_wall, _, _ = run_batch(inputs[:1], os.path.join(tmp, "one"))
        serial_wall, serial_rate, serial = run_batch(inputs, os.path.join(tmp, "serial"))
        ray_wall, ray_rate, on_ray = run_batch(inputs, os.path.join(tmp, "ray"), "--ray",
                                               "--workers", str(args.workers))
        bytes_in = sum(os.path.getsize(p) for p in inputs) / len(inputs)
        bytes_out = sum(os.path.getsize(e["output"]) for e in serial) / len(serial)
    cluster_start, batch_ms, trip_ms = scheduling_overhead(args.workers, args.noop)
    per_file = 1 / serial_rate
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at the end")
    print(f"{args.inputs} inputs, batch_retime.py (.blend sample rigs, "
          f"{bytes_in / 1e3:.0f} kB in, {bytes_out / 1e3:.0f} kB out per file); "
          "start to exit, and steady (first to last progress line)")
    print(f"  serial:         {serial_wall:6.1f} s  {args.inputs / serial_wall:5.2f} files/s;  "
          f"steady {serial_rate:5.2f} files/s ({per_file:.2f} s per file; one input alone "
          f"{one_wall:.1f} s start to exit)")
    print(f"  ray, {args.workers} workers: {ray_wall:6.1f} s  {args.inputs / ray_wall:5.2f} "
          f"files/s;  steady {ray_rate:5.2f} files/s  (speed-up {serial_wall / ray_wall:.2f}x "
          f"start to exit, {ray_rate / serial_rate:.2f}x steady)")
    task = sorted(e["seconds"] for e in on_ray)[len(on_ray) // 2]
    print(f"  a Ray task's own time (median): {task:.3f} s, against {per_file:.3f} s per file "
          f"serial: {args.workers} workers at most {args.workers * per_file / task:.2f}x")
    print(f"ray scheduling: local cluster of {args.workers} started in {cluster_start:.1f} s; "
          f"{batch_ms:.2f} ms per no-op task submitted at once, {trip_ms:.2f} ms round trip "
          "one at a time")
    workers = args.nodes * args.cores
    rate = workers / per_file
    print(f"projection: {args.library} clips on {args.nodes} nodes x {args.cores} cores "
          f"({workers} workers), {per_file:.2f} s per file:")
    print(f"  work {args.library / rate / 60:.1f} min ({rate:.0f} files/s); one driver submits "
          f"{1000 / batch_ms:.0f} tasks/s ({args.library * batch_ms / 1000:.0f} s for the "
          f"library); each worker boots bpy once (~{one_wall:.0f} s, in parallel)")
    print(f"  storage: {rate * (bytes_in + bytes_out) / 1e6:.0f} MB/s read+write at that rate "
          f"({rate * bytes_in / 1e6:.0f} MB/s in, {rate * bytes_out / 1e6:.0f} MB/s out)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
