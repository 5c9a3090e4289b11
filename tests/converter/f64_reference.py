"""Float64 PyTorch reference for a golden's inputs, for the live demo end-to-end test.

    /usr/bin/python3 tests/converter/f64_reference.py CK.safetensors GOLDEN.safetensors OUT.bin

Runs the spec PyTorch model (models/osmi3d.py) in float64 on the golden's inputs and writes the
vertices as raw little-endian float64 [N_q*2]. Why: the float32 golden of a deep random model has
its own rounding error (~1e-4 at the demo config), so the runtime, which accumulates in double, is
checked against the float64 result within the spec §13 tolerance, and against the float32 golden
within 1e-4 plus the golden's own measured error.
"""
import os
import sys

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "models"))
from osmi3d import load_checkpoint  # noqa: E402
from safetensors_io import load_file  # noqa: E402


def main() -> int:
    ck, golden, out = sys.argv[1:4]
    torch.set_num_threads(1)
    _, model = load_checkpoint(ck)
    model = model.double().eval()
    tensors, _ = load_file(golden)
    names = ("img", "seg", "h_llp", "h_vci", "ova_feats")
    kwargs = {n: tensors[n].double() for n in names if n in tensors}
    with torch.no_grad():
        y = model(**kwargs)
    if isinstance(y, tuple):
        y = y[0]
    y[0].contiguous().numpy().astype("<f8").tofile(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
