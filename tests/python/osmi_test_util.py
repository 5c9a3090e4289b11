"""Shared set-up for the Python reference tests: import path, one torch thread, temp dirs."""
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MODELS = os.path.join(ROOT, "models")
DATA = os.path.join(ROOT, "tests", "data")
PYTHON = "/usr/bin/python3"
if MODELS not in sys.path:
    sys.path.insert(0, MODELS)

import torch  # noqa: E402

torch.set_num_threads(1)
