"""PyTorch-side data for the converter's live end-to-end tests, in one process per case.

    /usr/bin/python3 tests/converter/live_reference.py CONFIG OUT_DIR [--dtype f32|f16|bf16]

Writes into OUT_DIR, using the project's PyTorch reference (models/):
  ck.safetensors       random checkpoint (make_checkpoint.py, seed 5, the given dtype)
  golden.safetensors   float32 golden inputs/outputs (make_golden.py, seed 6)
  vertices_f64.bin     the same model run in float64 on the golden's inputs: raw little-endian
                       float64 [N_q*2]. The float32 golden of a deep random model carries its own
                       rounding error, so the runtime (double accumulation) is checked against this.
  counts.json          models/count.py's §1/§8 per-row parameter and MAC counts
One process instead of four keeps torch's import cost out of the test time.
"""
import json
import os
import sys

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "models"))
import count  # noqa: E402
import make_checkpoint  # noqa: E402
import make_golden  # noqa: E402
from config import load_config  # noqa: E402
from osmi3d import load_checkpoint  # noqa: E402
from safetensors_io import load_file  # noqa: E402


def main() -> int:
    config, out = sys.argv[1], sys.argv[2]
    dtype = sys.argv[4] if len(sys.argv) > 4 and sys.argv[3] == "--dtype" else "f32"
    ck, golden = os.path.join(out, "ck.safetensors"), os.path.join(out, "golden.safetensors")
    if make_checkpoint.main(["--config", config, "--seed", "5", "--dtype", dtype, "-o", ck]) != 0:
        return 1
    if make_golden.main(["--checkpoint", ck, "--seed", "6", "-o", golden]) != 0:
        return 1
    torch.set_num_threads(1)
    _, model = load_checkpoint(ck)
    model = model.double().eval()
    tensors, _ = load_file(golden)
    names = ("img", "seg", "h_llp", "h_vci", "ova_feats")
    with torch.no_grad():
        y = model(**{n: tensors[n].double() for n in names if n in tensors})
    if isinstance(y, tuple):
        y = y[0]
    y[0].contiguous().numpy().astype("<f8").tofile(os.path.join(out, "vertices_f64.bin"))
    res = count.count(load_config(config))
    with open(os.path.join(out, "counts.json"), "w") as f:
        json.dump({"rows": [{"module": n, "params": p, "macs": m} for n, p, m in res["rows"]],
                   "params": res["params"], "macs": res["macs"],
                   "state_dict_entries": res["state_dict_entries"]}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
