"""Run a script's per-input work as Ray tasks: ``--ray [ADDRESS]`` and ``--workers N``.

Ray is an optional dependency of the scripts (``pip install -r
scripts/dev/cluster-requirements.txt``); it is imported only when ``--ray`` is given, and the
add-on never imports it. ``--ray`` alone starts a local cluster of ``--workers N`` worker
processes (default: the CPU count); ``--ray auto`` or ``--ray HOST:PORT`` connects to a
running cluster (``ray start --head`` ...), whose CPUs set the parallelism.

A script hands :func:`run` a list of picklable tasks and the names of two of its functions:
``worker_state(setup)`` (built once per worker process, where it boots bpy; cached at module
level) and ``run_task(state, task)`` (one input -> one result, the function its serial loop
uses too). Before every task a worker that has booted bpy resets it to an empty file, unless
the script sets ``TASK_OPENS_FILE = True``: its every task opens its input as the current file
first (``exchange.open_input``: a .blend replaces the file, an import starts from an empty
one), which is that reset already, so a second one would only cost time. Inputs
and outputs are paths on storage every node sees. A worker that dies mid-task (killed, out
of memory) is retried on another worker (:data:`MAX_RETRIES`); a deterministic failure is
part of the task's result, never raised, so it is reported once. Ctrl-C cancels the cluster's tasks,
shuts a local cluster down and exits 130 (:class:`Interrupted`).
"""
import argparse
import contextlib
import os
import signal
import socket
import sys
import threading
import time

import _cli

SCRIPTS = os.path.dirname(os.path.abspath(__file__))
MAX_RETRIES = 3
POLL_SECONDS = 0.2               # how often the driver looks at Ctrl-C while tasks run
INSTALL_HINT = "pip install -r scripts/dev/cluster-requirements.txt"
#: Environment a worker needs to see what the driver sees (the Blender user folder decides
#: which DeFT-Net package the scripts use).
FORWARDED_ENV = ("BLENDER_USER_RESOURCES", "DEFTNET_MOCAP")


class ClusterError(Exception):
    """Ray is missing or the cluster cannot be reached: one line, exit 2."""


class Interrupted(Exception):
    """Ctrl-C during a cluster run; the tasks were cancelled (exit 130)."""


def add_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--ray [ADDRESS]`` and ``--workers N`` to a script's parser."""
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="run the inputs as Ray tasks: alone, on a local cluster of "
                             "--workers processes; 'auto' or HOST:PORT, on a running cluster "
                             f"(needs Ray: {INSTALL_HINT})")
    parser.add_argument("--workers", type=_cli.positive_int, default=None, metavar="N",
                        help="worker processes of the local cluster (default: the CPU count)")


def check_options(parser: argparse.ArgumentParser, args) -> None:
    """Usage errors of the cluster options (exit 2)."""
    if args.workers is not None and args.ray is None:
        parser.error("--workers needs --ray")
    if args.workers is not None and args.ray != "local":
        parser.error("--workers sizes a local cluster; a running cluster's CPUs set its own")


def import_ray():
    """The ``ray`` module, or :class:`ClusterError` with how to install it."""
    try:
        import ray
    except ImportError:
        raise ClusterError(f"--ray needs Ray, which is not installed ({INSTALL_HINT})") from None
    return ray


# ---- the worker side ------------------------------------------------------------------
_STATE = {}


def _worker_task(script: str, setup, task):
    """One task in a worker: the script's state built once per process, an empty file (or
    the task's own input as the file, ``TASK_OPENS_FILE``), then ``run_task``. Returns
    ``(result, host, seconds)``."""
    import importlib
    module = importlib.import_module(script)
    key = (script, repr(setup))
    if key not in _STATE:
        _STATE.clear()
        _STATE[key] = module.worker_state(setup)
    if "bpy" in sys.modules and not getattr(module, "TASK_OPENS_FILE", False):  # .bvh: no bpy
        sys.modules["bpy"].ops.wm.read_homefile(use_empty=True)
    start = time.perf_counter()
    result = module.run_task(_STATE[key], task)
    return result, socket.gethostname(), round(time.perf_counter() - start, 3)


# ---- the driver side ------------------------------------------------------------------
def _start(ray, args):
    env = {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}
    env["PYTHONPATH"] = os.pathsep.join([SCRIPTS] + [p for p in os.environ.get(
        "PYTHONPATH", "").split(os.pathsep) if p])
    runtime_env = {"env_vars": env}
    try:
        if args.ray == "local":
            ray.init(num_cpus=args.workers or os.cpu_count() or 1, runtime_env=runtime_env,
                     include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            ray.init(address=args.ray, runtime_env=runtime_env, log_to_driver=False,
                     configure_logging=False)
    except Exception as err:        # ConnectionError, RuntimeError, ValueError: all one line
        raise ClusterError(f"cannot start or reach the Ray cluster {args.ray!r}: "
                           f"{_cli.one_line(err)}") from None


@contextlib.contextmanager
def session(args):
    """One cluster for every :func:`run` inside (``args.ray`` None: nothing to start), so a
    script that runs several batches (evaluate.py ``--both``, ``--bodies``) starts it once."""
    if args.ray is None:
        yield
        return
    ray = import_ray()
    _start(ray, args)
    try:
        yield
    finally:
        ray.shutdown()


def run(args, script: str, setup, tasks: list, on_done) -> list:
    """Run ``tasks`` as ``script``'s ``run_task`` on the cluster named by ``args.ray`` (each
    worker's state from ``worker_state(setup)``); the results in task order, each ``(result,
    host, seconds)``. ``on_done(index, result)`` is called as each task finishes (completion
    order). A task whose workers died more than :data:`MAX_RETRIES` times has a
    :class:`LostTask` (the reason) as its result."""
    ray = import_ray()
    pending = []
    stop = _CtrlC()
    own = not ray.is_initialized()            # else inside session(): its cluster stays up
    try:
        if own:
            _start(ray, args)
        stop.install()                        # after ray.init, which sets handlers of its own
        remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_worker_task)
        refs = [remote.remote(script, setup, task) for task in tasks]
        index = {ref: i for i, ref in enumerate(refs)}
        results = [None] * len(tasks)
        pending = list(refs)
        while pending and not stop.pressed:
            done, pending = ray.wait(pending, num_returns=1, timeout=POLL_SECONDS)
            for ref in done:
                i = index[ref]
                try:
                    results[i] = ray.get(ref)
                except ray.exceptions.RayError as err:
                    results[i] = (lost(err), None, None)
                on_done(i, results[i][0])
        if stop.pressed:
            raise KeyboardInterrupt
        return results
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise Interrupted(f"interrupted; cancelled {len(pending)} unfinished tasks") from None
    finally:
        stop.uninstall()
        if own:
            ray.shutdown()


class _CtrlC:
    """Ctrl-C (SIGINT) as a flag the driver's loop reads. A KeyboardInterrupt raised while
    Ray's own code runs a Python callback is swallowed there ("Exception ignored"), so the
    batch would run on; a flag set by our handler cannot be lost."""

    def __init__(self):
        self.pressed, self._previous = False, None

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._press)

    def _press(self, signum, frame):
        self.pressed = True

    def uninstall(self) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


def lost(err) -> "LostTask":
    """The result of a task Ray could not finish (its workers kept dying)."""
    return LostTask(f"the task failed on the cluster: {_cli.one_line(err)[:300]}")


class LostTask(str):
    """Why a task has no result (a script turns it into a failed report entry)."""


def interrupted(prog: str, err: Interrupted) -> int:
    """Print the one line of a Ctrl-C'd cluster run; the exit status (130)."""
    print(f"{prog}: {err}", file=sys.stderr, flush=True)
    return 130
