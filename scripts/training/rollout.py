"""Training on the add-on's rolled-out forecast (``train.py --rollout-frames``).

The add-on forecasts 25 frames by running the 10-frame graph three times, each pass on the
history extended by the previous passes' poses and re-expressed in the model frame of its
newest pose (:meth:`deftnet_addon.core.predict.Predictor.rollout_yup`). Trained on one pass,
the model never sees its own poses as history. :class:`Rollout` runs the later passes in
training as the add-on runs them, with the add-on's own :func:`~deftnet_addon.core.windows.
model_inputs` on the history rebuilt from a window's inputs, so a loss reaches every frame
of the forecast. The later passes' histories are detached (no gradient flows back through
the poses a pass was given, only through what it predicts); rigid frames leave the L2 error
unchanged, so each pass is scored against the truth in its own model frame.
"""
import numpy as np
import torch

from deftnet_addon.core.body import with_bone_lengths
from deftnet_addon.core.windows import model_inputs


class Rollout:
    """The later passes of the 25-frame forecast on training windows.

    Windows are the ones of :func:`datasets.build_windows` with ``extra_future`` frames:
    inputs (B, N, 3J or 6J) in the first pass's model frame, targets (B, M + frames, J, 3).
    ``canonical_bones`` (J,): a body-invariant model's bones (the windows' body, so the
    performer's bones too); ``reframe`` False keeps the identity frame (Human3.6M joints).
    """

    def __init__(self, frames, n_input, n_output, kernel, joints, canonical_bones=None,
                 reframe=True):
        self.frames, self.n_input, self.n_output = int(frames), int(n_input), int(n_output)
        self.kernel, self.joints, self.reframe = int(kernel), int(joints), reframe
        self.bones = None if canonical_bones is None else np.asarray(canonical_bones, float)

    @property
    def passes(self):
        """Graph passes the forecast takes (the first one included)."""
        return -(-self.frames // self.n_output)

    def history(self, inputs, shifts):
        """The observed poses (B, N + max shift, J, 3) behind inputs (B, N, D), in the first
        pass's model frame, right-aligned on the last pose, and which rows are whole: a
        window's second window (``shifts`` (B,) ints, DeFT) and its first one together hold
        its whole history only when the shift is at most N; the frames before a shorter
        history repeat its first pose."""
        x = np.asarray(inputs, np.float64)
        b, n = x.shape[:2]
        w1 = x[..., :3 * self.joints].reshape(b, n, self.joints, 3)
        if shifts is None:
            return w1, np.ones(b, dtype=bool)
        shifts = np.asarray(shifts, np.int64)
        w2 = x[..., 3 * self.joints:].reshape(b, n, self.joints, 3)
        most = int(shifts.max())
        # position p of the most - p frames before W1: W2's frame shift - (most - p), if any
        back = np.clip(shifts[:, None] - most + np.arange(most)[None, :], 0, n - 1)
        early = w2[np.arange(b)[:, None], back]
        return np.concatenate((early, w1), axis=1), shifts <= n

    def later_passes(self, net, inputs, first, targets, shifts, device=torch.device("cpu")):
        """Passes 2.. of ``net`` (its mode, train or eval, is kept) after the first pass's
        future ``first`` (B, T, 3J) on windows ``inputs`` (B, N, D) with ``targets``: their
        outputs (B, rest, 3J) and targets (B, rest, J, 3), each pass in the model frame of
        its newest pose (rest = frames - T), and the rows whose history is whole (B,) bool."""
        ext, whole = self.history(inputs, shifts)
        truth = np.asarray(targets, np.float64)[:, self.kernel:]
        m, t = self.kernel, self.n_output
        done = first.detach().cpu().numpy().astype(np.float64)
        ext = np.concatenate((ext, self._rebuilt(done)), axis=1)
        outs, tgts = [], []
        for k in range(1, self.passes):
            x, frame = model_inputs(ext, self.n_input, shifts, reframe=self.reframe,
                                    canonical_bones=self.bones, performer_bones=self.bones)
            y = net(torch.from_numpy(x).to(device))[:, m:, :3 * self.joints]
            outs.append(y)
            tgts.append(frame.yup_to_model(truth[:, k * t:(k + 1) * t]))
            if k + 1 < self.passes:
                new = y.detach().cpu().numpy().astype(np.float64).reshape(len(x), t, -1, 3)
                ext = np.concatenate((ext, frame.model_to_yup(frame.denormalise(new))), axis=1)
        rest = self.frames - t
        out = torch.cat(outs, dim=1)[:, :rest]
        tgt = torch.from_numpy(np.concatenate(tgts, axis=1)[:, :rest].astype(np.float32))
        return out, tgt.to(device), torch.from_numpy(whole).to(device)

    def _rebuilt(self, flat):
        """The first pass's future (B, T, 3J) as the add-on appends it: on the windows'
        bones (a body-invariant model), in the first pass's frame."""
        poses = flat.reshape(len(flat), self.n_output, self.joints, 3)
        if self.bones is None:
            return poses
        return with_bone_lengths(poses, np.broadcast_to(self.bones, (len(flat), self.joints)))
