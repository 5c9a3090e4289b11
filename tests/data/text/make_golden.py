#!/usr/bin/env python3
"""Writes tests/data/text/embeddings.json: osmi-hash-v1 vectors of a few sentences computed by
models/text_embed.py; the C++ HashTextEmbedder must reproduce them bit for bit."""
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "..", "models"))
import text_embed  # noqa: E402

SENTENCES = [
    "Go to the kitchen. Bring me the red cup left of the plant.",
    "bring me the pillow closest to the potted plant",
    "BRING me the PILLOW, closest to the potted-plant!!",
    "Take the second mug from the left on top of the shelf",
    "Café au lait à côté de la fenêtre",
    "a",
    "x1 y2 z3 4 5 6",
]
cases = []
for dim in (16, 64, 1536):
    for s in SENTENCES:
        v = text_embed.embed(s, dim)
        cases.append({"text": s, "dim": dim, "bits": [int(b) for b in v.view(np.uint32)]})
out = os.path.join(HERE, "embeddings.json") if len(sys.argv) < 2 else sys.argv[1]
with open(out, "w") as f:
    json.dump({"provider": text_embed.NAME, "cases": cases}, f)
print("wrote", out, len(cases), "cases")
