"""``scripts/batch_retime.py --ray``: the batch as Ray tasks gives the serial report (plus each
task's host and seconds), survives a worker killed mid-task, reports a bad input once, stops
on Ctrl-C, and says in one line when Ray is missing; ``render_grid.py`` and ``evaluate.py``
(sharded by clip) on the cluster give the serial results. One local cluster of 2 workers
serves the module (the scripts connect to it); the fault test starts its own with
``--workers 2``."""
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time

import bpy
import pytest
import ray

from helpers import MOCAP, ROOT, SAMPLE_RIG_INFO, SAMPLE_RIGS

BATCH = os.path.join(ROOT, "scripts", "batch_retime.py")
CLIPS = [os.path.join(MOCAP, "bandai_namco", "dataset-2_walk_normal_001.bvh"),
         os.path.join(MOCAP, "cmu_cc", "007_02.bvh")]
PER_TASK = ("host", "seconds")
PARTIAL = ".deftnet-partial-"


@pytest.fixture(scope="module")
def cluster():
    """The address of a local Ray cluster with 2 worker CPUs (stopped after the module)."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


def batch_cmd(tmp_path, inputs, out, *extra, report=None):
    cmd = [sys.executable, BATCH, *map(str, inputs), "--output-dir", str(out), *extra]
    return cmd + (["--report", str(report)] if report else [])


def batch_env(tmp_path, **extra):
    return dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"), **extra)


def run(tmp_path, inputs, out, *extra, report=None, env=None):
    proc = subprocess.run(batch_cmd(tmp_path, inputs, out, *extra, report=report),
                          env=env or batch_env(tmp_path), capture_output=True, text=True,
                          timeout=600)
    return proc.returncode, proc.stdout, proc.stderr


def sample_inputs():
    """The committed sample rigs, plus the shared clips when they are present."""
    rigs = sorted(os.path.join(SAMPLE_RIGS, n) for n in SAMPLE_RIG_INFO)
    return rigs + [c for c in CLIPS if os.path.isfile(c)]


def copies(tmp_path, n):
    """``n`` copies of the sample rigs under distinct names (distinct outputs)."""
    folder = tmp_path / "inputs"
    folder.mkdir()
    rigs = sorted(SAMPLE_RIG_INFO)
    for i in range(n):
        name = rigs[i % len(rigs)]
        shutil.copy(os.path.join(SAMPLE_RIGS, name), folder / f"{i:02d}_{name}")
    return sorted(folder.iterdir())


def verify_blend(path, entries):
    """The output reads back and holds each entry's source and periodic actions."""
    with bpy.data.libraries.load(str(path)) as (src, _dst):
        names = set(src.actions)
    for e in entries:
        assert {e["source_action"], e["action"]} <= names, (path, names)


def test_cluster_report_equals_serial_report(cluster, tmp_path):
    bad = tmp_path / "broken.blend"
    bad.write_bytes(b"BLENDER-v500 but not really a blend file")
    inputs = sample_inputs() + [bad]
    code, out_s, err_s = run(tmp_path, inputs, tmp_path / "serial", report=tmp_path / "s.json")
    assert code == 1, out_s + err_s                 # the broken file fails, the others do not
    code, out_r, err_r = run(tmp_path, inputs, tmp_path / "ray", "--ray", cluster,
                             report=tmp_path / "r.json")
    assert code == 1, out_r + err_r
    serial = json.loads((tmp_path / "s.json").read_text())["results"]
    clustered = json.loads((tmp_path / "r.json").read_text())["results"]
    assert [e["input"] for e in clustered] == [e["input"] for e in serial]
    for s, r in zip(serial, clustered):
        # a file refused at its header can take under the 1 ms the report resolves
        assert r["host"] == socket.gethostname()
        assert r["seconds"] > 0 if r["ok"] else r["seconds"] >= 0, r
        stripped = {k: v for k, v in r.items() if k not in PER_TASK}
        if stripped["output"]:                      # the same file name, in the other folder
            stripped["output"] = stripped["output"].replace(str(tmp_path / "ray"),
                                                            str(tmp_path / "serial"))
        assert stripped == s
    assert sum(e["ok"] for e in clustered) == len(inputs) - 1
    # the bad input: reported once (a failed result, not a task Ray retries), one line each
    (broken,) = [e for e in clustered if e["input"] == str(bad)]
    assert "not a readable .blend file" in broken["error"]
    lines = [ln for ln in out_r.splitlines() if ln.startswith("[")]
    assert len(lines) == len(inputs)
    assert len([ln for ln in lines if "broken.blend ... FAILED" in ln]) == 1
    for e in clustered:
        if e["ok"]:
            verify_blend(e["output"], [e])


def _descendants(pid):
    """{pid: command line} of every process under ``pid``."""
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    parents[int(entry)] = int(fh.read().rsplit(")", 1)[1].split()[1])
                with open(f"/proc/{entry}/cmdline", "rb") as fh:
                    parents[int(entry)] = (parents[int(entry)],
                                           fh.read().replace(b"\0", b" ").decode())
            except (OSError, ValueError, IndexError):
                parents.pop(int(entry), None)
    found, frontier = {}, {pid}
    while frontier:
        frontier = {p for p, (ppid, _cmd) in parents.items() if ppid in frontier} - set(found)
        found.update((p, parents[p][1]) for p in frontier)
    return found


class Reader(threading.Thread):
    """Collects a subprocess's stdout lines as they come."""

    def __init__(self, stream):
        super().__init__(daemon=True)
        self.stream, self.lines = stream, []

    def run(self):
        for line in self.stream:
            self.lines.append(line)

    def wait_for(self, text, timeout=300):
        end = time.monotonic() + timeout
        while time.monotonic() < end and not any(text in ln for ln in self.lines):
            time.sleep(0.05)
        assert any(text in ln for ln in self.lines), "".join(self.lines)


def test_worker_killed_mid_task_is_retried_and_outputs_stay_whole(tmp_path):
    inputs = copies(tmp_path, 10)
    out, report = tmp_path / "out", tmp_path / "r.json"
    proc = subprocess.Popen(batch_cmd(tmp_path, inputs, out, "--ray", "--workers", "2",
                                      report=report),
                            env=batch_env(tmp_path), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    reader = Reader(proc.stdout)
    reader.start()
    try:
        reader.wait_for("] 0")                      # the first input is done: workers are warm
        victim = None
        end = time.monotonic() + 60
        while victim is None and time.monotonic() < end and proc.poll() is None:
            busy = [p for p, cmd in _descendants(proc.pid).items()
                    if cmd.startswith("ray::_worker_task")]
            victim = busy[0] if busy else None
            time.sleep(0.02)
        assert victim is not None, "no Ray worker was running a task: " + "".join(reader.lines)
        os.kill(victim, signal.SIGKILL)
        assert proc.wait(timeout=600) == 0, "".join(reader.lines)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(timeout=10)
    results = json.loads(report.read_text())["results"]
    assert [e["input"] for e in results] == [str(p) for p in inputs]
    assert all(e["ok"] for e in results), results
    for e in results:
        verify_blend(e["output"], [e])
    assert not [p for p in os.listdir(out) if PARTIAL in p or p.endswith("@")]
    assert len([ln for ln in reader.lines if ln.startswith("[")]) == len(inputs)


def test_ctrl_c_cancels_the_tasks_and_exits_130(cluster, tmp_path):
    inputs = copies(tmp_path, 12)
    out = tmp_path / "out"
    proc = subprocess.Popen(batch_cmd(tmp_path, inputs, out, "--ray", cluster),
                            env=batch_env(tmp_path), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    reader = Reader(proc.stdout)
    reader.start()
    try:
        reader.wait_for("] 0")
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=120) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
    err = proc.stderr.read()
    assert err.splitlines() == [err.strip()] and "interrupted; cancelled" in err, err
    reader.join(timeout=10)
    assert len([ln for ln in reader.lines if ln.startswith("[")]) < len(inputs)
    time.sleep(1)                                    # the cancelled tasks are gone: no new file
    written = sorted(os.listdir(out))
    time.sleep(3)
    assert sorted(os.listdir(out)) == written
    for name in written:                             # a killed save leaves only a temporary
        if PARTIAL not in name:
            with bpy.data.libraries.load(str(out / name)) as (src, _dst):
                assert len(src.actions) >= 2, name


def test_ray_missing_is_one_line_and_exit_2(tmp_path):
    shim = tmp_path / "shim" / "ray"
    shim.mkdir(parents=True)
    (shim / "__init__.py").write_text("raise ImportError('no ray here')\n")
    env = batch_env(tmp_path, PYTHONPATH=str(shim.parent))
    code, out, err = run(tmp_path, [os.path.join(SAMPLE_RIGS, "mixamo_walk.blend")],
                         tmp_path / "out", "--ray", env=env)
    assert code == 2 and out == ""
    assert err.splitlines() == ["batch_retime.py: error: --ray needs Ray, which is not "
                                "installed (pip install -r scripts/dev/cluster-requirements.txt)"]


def test_the_add_on_never_imports_ray():
    for folder, _dirs, files in os.walk(os.path.join(ROOT, "deftnet_addon")):
        for name in files:
            if name.endswith(".py"):
                with open(os.path.join(folder, name), encoding="utf-8") as fh:
                    text = fh.read()
                assert "import ray" not in text and "from ray" not in text, name


def test_render_grid_on_the_cluster_renders_every_input(cluster, tmp_path):
    rigs = [os.path.join(SAMPLE_RIGS, n) for n in ("metarig_walk.blend", "mixamo_walk.blend")]
    bad = tmp_path / "missing.bvh"
    grid = [sys.executable, os.path.join(ROOT, "scripts", "render_grid.py"), *rigs, str(bad),
            "--rows", "original", "--frames", "20,30"]
    for name, extra in (("serial", []), ("ray", ["--ray", cluster])):
        (tmp_path / name).mkdir()
        proc = subprocess.run(grid + ["--output-dir", str(tmp_path / name), *extra],
                              env=batch_env(tmp_path), capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 1, proc.stdout + proc.stderr
        assert [ln for ln in proc.stderr.splitlines() if "error" in ln] == [
            f"render_grid.py: error: missing.bvh: file not found: {bad}"]
        assert sorted(os.listdir(tmp_path / name)) == ["metarig_walk.png", "mixamo_walk.png"]
    for png in ("metarig_walk.png", "mixamo_walk.png"):
        sizes = []
        for name in ("serial", "ray"):
            img = bpy.data.images.load(str(tmp_path / name / png))
            sizes.append(tuple(img.size))
            bpy.data.images.remove(img)
        assert sizes[0] == sizes[1] and sizes[0][0] > 0


def test_evaluate_sharded_by_clip_gives_the_serial_figures(cluster, tmp_path, empty_scene):
    from helpers import open_sample_rig
    data = tmp_path / "data"
    data.mkdir()
    for name in ("metarig_walk.blend", "mixamo_walk.blend"):
        open_sample_rig(name)
        bpy.ops.export_anim.bvh(filepath=str(data / name.replace(".blend", ".bvh")),
                                frame_start=bpy.context.scene.frame_start,
                                frame_end=bpy.context.scene.frame_end)
    reports = []
    for extra in ([], ["--ray", cluster]):
        report = tmp_path / f"eval-{len(reports)}.json"
        proc = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "evaluate.py"),
                               "--data", str(data), "--all-files", "--frames", "10", "--both",
                               "--models", "zero_velocity,constant_velocity",
                               "--report", str(report), *extra],
                              env=batch_env(tmp_path), capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        reports.append(json.loads(report.read_text()))
    assert reports[0] == reports[1]                  # --both: two batches on one cluster
    assert len(reports[0]["original"]["clips"]) == 2 and reports[0]["original"]["windows"] > 0
    assert reports[0]["retimed"]["windows"] > 0
