"""Build the installable extension zip(s) with Blender's own extension builder.

Stages ``blender_manifest.toml`` + the ``deftnet_addon`` package (less its training- and
evaluation-only modules and result files, :data:`NOT_SHIPPED`) + the onnxruntime wheels
(downloaded once into ``wheels/`` with pip, cp311 for Blender 4.2-5.0 and cp313 for 5.1+),
validates the manifest and runs ``blender_ext.py build``.

    python scripts/dev/build_extension.py [--output-dir dist] [--platform linux-x64] [--all-platforms]

Runs with any Python that has the ``bpy`` wheel installed (it only locates the builder
inside it), or inside Blender: ``blender --background --python scripts/dev/build_extension.py -- ARGS``.
"""
import argparse
import glob
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ORT_VERSION = "1.32.0"
PYTHONS = ("3.11", "3.13")
PLATFORMS = {            # Blender platform -> pip platform tag of the onnxruntime wheel
    "linux-x64": "manylinux_2_28_x86_64",
    "linux-arm64": "manylinux_2_28_aarch64",
    "windows-x64": "win_amd64",
    "windows-arm64": "win_arm64",
    "macos-arm64": "macosx_14_0_arm64",
}

# Training/evaluation-only parts of deftnet_addon: the scripts and tests use them from the
# repository; the zip leaves them out, and the build fails when a shipped module imports one.
NOT_SHIPPED_MODULES = ("anchors", "contact_scoring", "h36m", "h36m_clips", "mocap")
NOT_SHIPPED = tuple(f"core/{m}.py" for m in NOT_SHIPPED_MODULES) + (
    "models/evaluation*.json", "models/evaluation*.png")


def blender_scripts_dir():
    """The ``scripts`` folder of the bpy wheel (or of the running Blender)."""
    if "bpy" in sys.modules:
        return sys.modules["bpy"].utils.system_resource('SCRIPTS')
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        sys.exit("error: the bpy wheel is not installed in this Python (pip install bpy)")
    base = list(spec.submodule_search_locations)[0]
    found = glob.glob(os.path.join(base, "*", "scripts", "addons_core", "bl_pkg"))
    if not found:
        sys.exit(f"error: no Blender extension builder found under {base}")
    return os.path.dirname(os.path.dirname(found[0]))


def _python():
    """A Python interpreter: this one, or ``python3`` when running inside Blender."""
    return "python3" if os.path.basename(sys.executable).startswith("blender") else sys.executable


def fetch_wheels(platforms, cache):
    """Download (once) the onnxruntime wheels for ``platforms``; return their paths."""
    os.makedirs(cache, exist_ok=True)
    paths = []
    for platform in platforms:
        tag = PLATFORMS[platform]
        for py in PYTHONS:
            abi = "cp" + py.replace(".", "")
            pattern = os.path.join(cache, f"onnxruntime-{ORT_VERSION}-{abi}-{abi}-*{tag}*.whl")
            hits = glob.glob(pattern)
            if not hits:
                print(f"downloading onnxruntime {ORT_VERSION} for {platform}, Python {py}", flush=True)
                subprocess.run([_python(), "-m", "pip",
                                "download", f"onnxruntime=={ORT_VERSION}", "--no-deps",
                                "--only-binary=:all:", "--python-version", py,
                                "--platform", tag, "--dest", cache, "--quiet"], check=True)
                hits = glob.glob(pattern)
            if not hits:
                sys.exit(f"error: no onnxruntime wheel for {platform} / Python {py}")
            paths.append(sorted(hits)[-1])
    return paths


def _leave_out_unshipped(stage_dir):
    """Delete :data:`NOT_SHIPPED` from the staged package; exit when a shipped module still
    imports one of the left-out modules."""
    for pattern in NOT_SHIPPED:
        for path in glob.glob(os.path.join(stage_dir, pattern)):
            os.remove(path)
    names = "|".join(NOT_SHIPPED_MODULES)
    uses = re.compile(rf"^\s*from\s+\.+(core\.)?({names})\b"
                      rf"|^\s*from\s+\.+(core)?\s+import\s+[^#\n]*\b({names})\b", re.M)
    for path in glob.glob(os.path.join(stage_dir, "**", "*.py"), recursive=True):
        with open(path, encoding="utf-8") as f:
            hit = uses.search(f.read())
        if hit:
            sys.exit(f"error: {os.path.relpath(path, stage_dir)} imports a module that is not "
                     f"shipped: {hit.group(0).strip()}")


def stage(stage_dir, wheels, platforms):
    """Copy the package, wheels and a manifest listing them into ``stage_dir``."""
    shutil.copytree(os.path.join(ROOT, "deftnet_addon"), stage_dir,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    _leave_out_unshipped(stage_dir)
    os.makedirs(os.path.join(stage_dir, "wheels"))
    for w in wheels:
        shutil.copy2(w, os.path.join(stage_dir, "wheels"))
    with open(os.path.join(ROOT, "blender_manifest.toml"), encoding="utf-8") as f:
        manifest = f.read()
    listed = ",\n".join(f'  "./wheels/{os.path.basename(w)}"' for w in wheels)
    manifest = re.sub(r"(?m)^wheels = \[.*?\]", f"wheels = [\n{listed},\n]", manifest, flags=re.S)
    manifest = re.sub(r"(?m)^platforms = \[.*?\]",
                      "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]", manifest)
    with open(os.path.join(stage_dir, "blender_manifest.toml"), "w", encoding="utf-8") as f:
        f.write(manifest)


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output-dir", default=os.path.join(ROOT, "dist"))
    parser.add_argument("--platform", action="append", choices=sorted(PLATFORMS),
                        help="build for this platform only (repeatable); default: this machine's")
    parser.add_argument("--all-platforms", action="store_true",
                        help="one zip per declared platform (build --split-platforms)")
    parser.add_argument("--wheel-cache", default=os.path.join(ROOT, "wheels"))
    args = parser.parse_args(argv)
    platforms = sorted(PLATFORMS) if args.all_platforms else (args.platform or ["linux-x64"])
    scripts = blender_scripts_dir()
    cli = os.path.join(scripts, "addons_core", "bl_pkg", "cli", "blender_ext.py")
    tags = os.path.join(scripts, "modules", "_bpy_internal", "extensions", "tags.py")
    wheels = fetch_wheels(platforms, args.wheel_cache)
    os.makedirs(args.output_dir, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="deftnet_stage_") as tmp:
        stage_dir = os.path.join(tmp, "deftnet")
        stage(stage_dir, wheels, platforms)
        python = _python()
        subprocess.run([python, cli, "validate", stage_dir, f"--valid-tags={tags}"], check=True)
        cmd = [python, cli, "build", "--source-dir", stage_dir, "--output-dir", args.output_dir,
               f"--valid-tags={tags}"]
        if len(platforms) > 1:
            cmd.append("--split-platforms")
        subprocess.run(cmd, check=True)
    built = sorted(glob.glob(os.path.join(args.output_dir, "deftnet-*.zip")))
    for path in built:
        print(path)
    return 0


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    sys.exit(main(argv))
