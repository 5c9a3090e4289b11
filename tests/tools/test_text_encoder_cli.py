#!/usr/bin/env python3
"""The text encoder travels with the model (issue 6): a checkpoint's __metadata__["text_encoder"]
is recorded by osmi-convert, shown by `osmi info`, and used by `osmi run --instruction/--description`;
an unknown name fails conversion (and loading) with an exact one-line error; a model without one
refuses texts naming the .npy it needs.

The checkpoints are the committed tiny one with its safetensors header rewritten here (no torch).
The texts' vertices must equal those from --llp/--vci files holding models/text_embed.py's vectors
of the same texts, so the C++ embedder inside the Pipeline matches the Python one used in training.
usage: test_text_encoder_cli.py OSMI OSMI_CONVERT TINY_CHECKPOINT REPO_ROOT"""
import json
import os
import shutil
import sys
import tempfile

import numpy as np
from PIL import Image

osmi, convert, ckpt, root = sys.argv[1:5]
sys.path.insert(0, os.path.join(root, "models"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import text_embed  # noqa: E402
from osmi_cli_util import Checks, checkpoint_config, ok_run, with_metadata  # noqa: E402

tmp = tempfile.mkdtemp(prefix="osmi_text_enc_")
checks = Checks()
check, fails_with = checks.check, checks.fails_with


# ---- a checkpoint that names osmi-hash-v1 ----
te_ckpt = with_metadata(ckpt, os.path.join(tmp, "te.safetensors"), text_encoder="osmi-hash-v1")
te_model = os.path.join(tmp, "te.osmi")
out = ok_run(convert, "--weights", te_ckpt, "-o", te_model)
check(out.strip().endswith(", text encoder osmi-hash-v1"), "osmi-convert's summary names the text encoder")
info = json.loads(ok_run(osmi, "info", te_model, "--json"))
check(info["text_encoder"] == "osmi-hash-v1", f"info --json text_encoder = {info['text_encoder']!r}")
check("text encoder osmi-hash-v1" in ok_run(osmi, "info", te_model), "info prints the text encoder")

cfg = checkpoint_config(ckpt)
H, W, d_llp, d_vci = cfg["H"], cfg["W"], cfg["d_llp"], cfg["d_vci"]
rng = np.random.default_rng(6)
img, seg, ova = (os.path.join(tmp, n) for n in ("img.png", "seg.png", "ova.npy"))
Image.fromarray(rng.integers(0, 256, (H, W, 3), dtype=np.uint8)).save(img)
Image.fromarray(rng.integers(0, 256, (H, W, 3), dtype=np.uint8)).save(seg)
np.save(ova, rng.standard_normal((cfg["N_near"], cfg["d_os"])).astype(np.float32))
instruction = "Go to the kitchen. Bring me the red cup left of the plant."
description = "A kitchen with a table, two chairs and a plant by the window."
base = [osmi, "run", "--model", te_model, "--image", img, "--seg", seg, "--ova", ova, "--json"]
by_text = json.loads(ok_run(*base, "--instruction", instruction, "--description", description,
                            "--overlay", os.path.join(tmp, "overlay.png")))
check(by_text["providers"]["text"] == "osmi-hash-v1" and by_text["providers"]["llp"] == "text"
      and by_text["providers"]["vci"] == "text", f"providers {by_text['providers']}")
check(os.path.getsize(os.path.join(tmp, "overlay.png")) > 0, "overlay written with the instruction caption")
llp, vci = os.path.join(tmp, "llp.npy"), os.path.join(tmp, "vci.npy")
np.save(llp, text_embed.embed(instruction, d_llp).astype(np.float32))
np.save(vci, text_embed.embed(description, d_vci).astype(np.float32))
by_npy = json.loads(ok_run(*base, "--llp", llp, "--vci", vci))
check(by_npy["providers"]["text"] == "unused" and by_npy["providers"]["llp"] == "npy", "npy run: text provider unused")
check(by_text["vertices_normalized"] == by_npy["vertices_normalized"],
      "texts embedded in the runtime give the same vertices as text_embed.py's vectors")
other = json.loads(ok_run(*base, "--instruction", "Bring me the blue chair.", "--description", description))
check(other["vertices_normalized"] != by_text["vertices_normalized"], "another instruction moves the polygon")

fails_with(base + ["--instruction", " ... !? ", "--vci", vci], "osmi run: --instruction: text has no words to embed (' ... !? ')",
           "wordless instruction")
fails_with(base + ["--instruction", "", "--vci", vci], "osmi run: --instruction: text has no words to embed ('')",
           "empty instruction")
fails_with(base + ["--llp", llp, "--description", "--"], "osmi run: --description: text has no words to embed ('--')",
           "wordless description")
fails_with(base + ["--instruction", "\n\t.\n", "--vci", vci], "osmi run: --instruction: text has no words to embed ('  . ')",
           "a wordless multi-line instruction stays a one-line error")
fails_with(base + ["--llp", llp, "--instruction", instruction, "--vci", vci], "osmi run: give --llp or --instruction, not both",
           "--llp and --instruction")
fails_with(base + ["--vci", vci], f"osmi run: --llp H.npy or --instruction TEXT is required (instruction, [{d_llp}])",
           "no instruction at all")

# ---- d_vci != d_llp: the description is embedded at its own width (needs torch for the checkpoint) ----
try:
    import torch  # noqa: F401
    have_torch = True
except ImportError:
    have_torch = False
    print("note: no torch; the d_vci != d_llp model is not built")
if have_torch:
    wide_cfg = dict(cfg, d_vci=d_llp + 8)
    wide_cfg_path = os.path.join(tmp, "wide.json")
    with open(wide_cfg_path, "w") as f:
        json.dump(wide_cfg, f)
    wide_ckpt, wide_model = os.path.join(tmp, "wide.safetensors"), os.path.join(tmp, "wide.osmi")
    ok_run(sys.executable, os.path.join(root, "models", "make_checkpoint.py"), "--config", wide_cfg_path, "--seed", "3",
           "--text-encoder", "osmi-hash-v1", "-o", wide_ckpt)
    ok_run(convert, "--weights", wide_ckpt, "-o", wide_model)
    wide_vci = os.path.join(tmp, "wide_vci.npy")
    np.save(wide_vci, text_embed.embed(description, d_llp + 8).astype(np.float32))
    wide = [osmi, "run", "--model", wide_model, "--image", img, "--seg", seg, "--ova", ova, "--json"]
    a = json.loads(ok_run(*wide, "--instruction", instruction, "--description", description))
    b = json.loads(ok_run(*wide, "--llp", llp, "--vci", wide_vci))
    check(a["vertices_normalized"] == b["vertices_normalized"],
          f"d_vci {d_llp + 8} != d_llp {d_llp}: texts give the vertices of text_embed.py's vectors")

# ---- an unknown name: conversion fails naming it and the known ones ----
bad_ckpt = with_metadata(ckpt, os.path.join(tmp, "bad.safetensors"), text_encoder="ada-002")
fails_with([convert, "--weights", bad_ckpt, "-o", os.path.join(tmp, "bad.osmi")],
           f"osmi-convert: {bad_ckpt}: checkpoint __metadata__ text_encoder 'ada-002' is not a text encoder this "
           "runtime knows (known: osmi-hash-v1)", "unknown text encoder at conversion")
check(not os.path.exists(os.path.join(tmp, "bad.osmi")), "no model written for an unknown text encoder")
# Other metadata keys stay ignored, as before.
extra_ckpt = with_metadata(ckpt, os.path.join(tmp, "extra.safetensors"), format="pt", text_encoder="osmi-hash-v1")
ok_run(convert, "--weights", extra_ckpt, "-o", os.path.join(tmp, "extra.osmi"))
check(True, "unrelated metadata keys are still accepted")

# ---- a model file naming an encoder this runtime lacks (same-length patch; checksum skipped) ----
patched = os.path.join(tmp, "patched.osmi")
shutil.copy(te_model, patched)
blob = bytearray(open(patched, "rb").read())
at = blob.find(b"osmi-hash-v1")
check(at > 0 and blob.find(b"osmi-hash-v1", at + 1) < 0, "the name appears once in the model file")
blob[at:at + 12] = b"osmi-hash-v9"
open(patched, "wb").write(blob)
fails_with([osmi, "info", patched, "--no-verify-checksum"],
           f"osmi info: '{patched}': model needs text encoder 'osmi-hash-v9', this runtime knows: osmi-hash-v1",
           "loader refuses an unknown text encoder")

# ---- no text encoder: none reported, texts refused naming the vectors ----
plain = os.path.join(tmp, "plain.osmi")
ok_run(convert, "--weights", ckpt, "-o", plain)
info = json.loads(ok_run(osmi, "info", plain, "--json"))
check(info["text_encoder"] is None, f"info --json text_encoder = {info['text_encoder']!r} for a plain checkpoint")
plain_base = [osmi, "run", "--model", plain, "--image", img, "--seg", seg, "--ova", ova]
fails_with(plain_base + ["--instruction", instruction, "--vci", vci],
           f"osmi run: --instruction: this model has no text encoder; pass the instruction's embedding as --llp H.npy "
           f"([{d_llp}] float32)", "instruction refused without a text encoder")
fails_with(plain_base + ["--llp", llp, "--description", description],
           f"osmi run: --description: this model has no text encoder; pass the description's embedding as --vci H.npy "
           f"([{d_vci}] float32)", "description refused without a text encoder")
fails_with(plain_base + ["--vci", vci], f"osmi run: --llp H.npy is required (instruction embedding, [{d_llp}])",
           "--llp required without a text encoder")

if not checks.failures and os.environ.get("OSMI_KEEP_TMP") != "1":
    shutil.rmtree(tmp, ignore_errors=True)
checks.exit()
