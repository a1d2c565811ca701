"""Shared set-up of the ghost and grid tests: a walking armature (the committed metarig
sample, or the shared mocap's BVH) and a predictor.

When the shipped ONNX models are present the real :class:`core.predict.Predictor` is used.
Otherwise :class:`StandInPredictor` keeps the whole real pipeline (resampling, model frames,
dual window, rollout) and replaces only the ONNX graph pass by a numpy extrapolation, so
the Blender side is still tested end to end.
"""
import os

import numpy as np

import bpy

from helpers import MOCAP, SAMPLE_RIGS, import_bvh, installed, activate

WALK = os.path.join(MOCAP, "bandai_namco", "dataset-1_walk_normal_001.bvh")
SAMPLE_WALK = os.path.join(SAMPLE_RIGS, "metarig_walk.blend")    # 194 frames at 24 fps
SAMPLE_WALKER = "MetarigWalker"


def models_shipped():
    cfg = installed("core.config")
    return all(os.path.isfile(os.path.join(cfg.MODELS_DIR, f))
               for f in ("histrep.onnx", "deftnet.onnx"))


def stand_in_class():
    predict = installed("core.predict")
    config = installed("core.config")

    class StandInPredictor(predict.Predictor):
        """Real Predictor with the graph pass replaced (constant velocity, model-specific damping)."""

        def __init__(self):                                # no onnxruntime sessions
            self.config = config.load_config()
            self.model_dir = self.config["_dir"]
            self.fps = float(self.config["fps"])
            self.n_input = int(self.config["input_frames"])
            self.n_output = int(self.config["output_frames"])
            self.joints = tuple(self.config["joints"])
            self.ort_version = "stand-in"
            self.threads = 1
            self.sessions = {name: None for name in self.config["models"]}

        def run(self, model, inputs):
            j3 = 3 * len(self.joints)
            x = np.asarray(inputs, np.float32)[..., :j3]
            vel = x[:, -1] - x[:, -2]
            damp = 1.0 if model == "deftnet" else 0.5
            steps = np.arange(1, self.n_output + 1, dtype=np.float32)[None, :, None]
            return x[:, -1:, :] + damp * steps * vel[:, None, :]

    return StandInPredictor


def predictor():
    """The predictor the tests use (real when the models are shipped), installed into ghosts."""
    ghosts = installed("blender.ghosts")
    if models_shipped():
        ghosts.set_predictor(None)
        return ghosts.get_predictor(1)
    p = stand_in_class()()
    ghosts.set_predictor(p)
    return p


def load_walk():
    """The shared mocap's walk imported as a BVH armature (active)."""
    arm = import_bvh(WALK)
    activate(arm)
    return arm


def load_sample_walk():
    """The committed metarig walk opened as the current file; its armature (active)."""
    bpy.ops.wm.open_mainfile(filepath=SAMPLE_WALK, load_ui=False)
    arm = bpy.data.objects[SAMPLE_WALKER]
    activate(arm)
    return arm
