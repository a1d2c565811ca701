"""ONNX export of a trained model (future frames only) with a parity check vs PyTorch.

Re-export a checkpoint:
  python scripts/training/export_onnx.py --checkpoint DIR/histrep.pt --model histrep
        --data ../shared/data/mocap --out deftnet_addon/models/histrep.onnx
"""
import argparse
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from models import AttModel, FutureHead, load_checkpoint  # noqa: E402


def export(model, out_features, path, example, opset=17):
    """Write ``path``: input ``x`` (B, N, D), output ``y`` (B, T, out_features); batch dynamic."""
    head = FutureHead(model, out_features).eval()
    x = torch.as_tensor(example[:2], dtype=torch.float32)
    kwargs = dict(input_names=["x"], output_names=["y"], opset_version=opset,
                  dynamic_axes={"x": {0: "batch"}, "y": {0: "batch"}})
    try:
        torch.onnx.export(head, (x,), path, dynamo=False, **kwargs)
    except TypeError:                       # torch without the dynamo switch
        torch.onnx.export(head, (x,), path, **kwargs)
    return head


def parity(head, path, inputs, tol=1e-3, batch=64):
    """Max |onnxruntime - PyTorch| in mm over ``inputs``; raises AssertionError over ``tol``."""
    import onnxruntime as ort
    sess = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    worst = 0.0
    with torch.no_grad():
        for i in range(0, len(inputs), batch):
            x = np.ascontiguousarray(inputs[i:i + batch], dtype=np.float32)
            ref = head(torch.from_numpy(x)).numpy()
            got = sess.run(["y"], {"x": x})[0]
            worst = max(worst, float(np.abs(ref - got).max()))
    if not worst < tol:
        raise AssertionError(f"ONNX parity failed: max abs diff {worst:.3g} mm >= {tol} mm")
    return worst


def main(argv=None):
    import datasets
    from deftnet_addon.core.config import canonical_bones, load_config
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--model", choices=("histrep", "deftnet"), required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    cfg = load_config()
    state = load_checkpoint(args.checkpoint)
    hp = state["hp"]
    model = AttModel(state["d_in"], d_model=hp["d_model"], num_stage=hp["num_stage"],
                     kernel_size=cfg["kernel_size"], dct_n=cfg["dct_n"],
                     input_n=cfg["input_frames"], output_n=cfg["output_frames"],
                     future_pad=hp.get("future_pad", "last"),     # first-release checkpoints
                     second_window_nodes=hp.get("second_window_nodes"))
    model.load_state_dict(state["state_dict"])
    model.eval()
    mcfg = cfg["models"][args.model]
    clips = datasets.load_clips(args.data, cfg["split"], "validation",
                                retimed=bool(mcfg.get("dual_window")))
    val = datasets.build_windows(clips, cfg, mcfg, stride=5,
                                 canonical_bones=canonical_bones(cfg, args.model))
    head = export(model, 3 * len(cfg["joints"]), args.out, val["inputs"])
    print(f"exported {args.out}; parity max abs diff "
          f"{parity(head, args.out, val['inputs'][:512]):.2e} mm")


if __name__ == "__main__":
    try:
        main()
    except (OSError, ValueError) as exc:         # a bad checkpoint or output path: one line
        sys.exit(f"error: {exc}")
