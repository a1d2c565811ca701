"""ONNX export of a trained model (future frames only) with a parity check vs PyTorch."""
import numpy as np
import torch

from models import FutureHead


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
