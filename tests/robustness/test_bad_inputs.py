#!/usr/bin/env python3
"""Issue 8's bad-input matrix, end to end through the shipped binaries: every case must exit
non-zero (never by a signal), print exactly ONE line on stderr, and that line must be exactly the
expected message (which names the input and the problem). Rows:
  model     truncated, garbled (checksum), empty, oversized (trailing bytes), newer schema version,
            not a model at all, a directory
  checkpoint (osmi-convert) missing, extra, mis-shaped, wrong-dtype tensor; truncated
  images    not an image, empty file, wrong channel count (grey, grey+alpha), 16-bit
  features  NaN and Inf in --llp, --vci, --ova; NaN/Inf features in a PLY
  clouds    fewer than N_near points, NaN coordinates, missing feature / coordinate properties
  camera    not three numbers (two, four, text, empty part, NaN)
  CLI       unknown flags, out-of-range numbers (--threads 0/-1/huge, --budget-ms -1/nan,
            --iters 0, --warmup -1, --rate -5/0)
Usage: test_bad_inputs.py OSMI OSMI_CONVERT REPO_ROOT   (OSMI_PRINT_ACTUAL=1 prints what each
case produced, for updating an expectation after a deliberate message change)."""
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile

import numpy as np
from PIL import Image

osmi, convert, root = sys.argv[1], sys.argv[2], sys.argv[3]
tmp = tempfile.mkdtemp(prefix="osmi_bad_inputs_")
ckpt = os.path.join(root, "tests/data/e2e_tiny/checkpoint.safetensors")
cfg = json.load(open(os.path.join(root, "tests/data/e2e_tiny/config.json")))
D_LLP, D_VCI, D_OS, N_NEAR, W, H = cfg["d_llp"], cfg["d_vci"], cfg["d_os"], cfg["N_near"], cfg["W"], cfg["H"]


def p(name):
    return os.path.join(tmp, name)


def write_bytes(name, data):
    with open(p(name), "wb") as f:
        f.write(data)
    return p(name)


# --- a good model and good inputs -------------------------------------------------------------
model = p("tiny.osmi")
r = subprocess.run([convert, "--weights", ckpt, "-o", model], capture_output=True, text=True)
if r.returncode != 0:
    sys.exit(f"cannot convert the tiny checkpoint: {r.stderr}")
good = open(model, "rb").read()
rng = np.random.default_rng(0)
img = p("img.png")
Image.fromarray(rng.integers(0, 256, (H, W, 3), dtype=np.uint8)).save(img)
llp, vci, ova = p("llp.npy"), p("vci.npy"), p("ova.npy")
np.save(llp, rng.standard_normal(D_LLP).astype(np.float32))
np.save(vci, rng.standard_normal(D_VCI).astype(np.float32))
np.save(ova, rng.standard_normal((N_NEAR, D_OS)).astype(np.float32))


def bad_vector(name, d, value, index):
    a = rng.standard_normal(d).astype(np.float32)
    a.flat[index] = value
    np.save(p(name), a)
    return p(name)


def run_args(**over):
    """osmi run argv with every input good unless overridden (None drops a flag)."""
    args = {"--model": model, "--image": img, "--llp": llp, "--vci": vci, "--ova": ova}
    args.update(over)
    out = ["run"]
    for k, v in args.items():
        if v is not None:
            out += [k, v]
    return out


# --- model files ------------------------------------------------------------------------------
truncated = write_bytes("truncated.osmi", good[: len(good) // 2])
garbled_b = bytearray(good)
garbled_b[len(good) // 2] ^= 0x5A
garbled = write_bytes("garbled.osmi", bytes(garbled_b))
empty_model = write_bytes("empty.osmi", b"")
oversized = write_bytes("oversized.osmi", good + b"\0" * 4096)
text_model = write_bytes("text.osmi", b"hello, this is not a model file at all " * 10)
os.mkdir(p("dir.osmi"))


def newer_schema(data):
    """Bumps Model.schema_version (field 0 of the FlatBuffer root, schema runtime/schema/
    osmi_model.fbs) and recomputes the header's XXH64 so only the version is wrong."""
    import xxhash
    b = bytearray(data)
    fb = struct.unpack_from("<Q", b, 16)[0]  # FileHeader.flatbuffer_offset
    table = fb + struct.unpack_from("<I", b, fb)[0]
    vtable = table - struct.unpack_from("<i", b, table)[0]
    field0 = struct.unpack_from("<H", b, vtable + 4)[0]
    assert field0, "schema_version not stored"
    version = struct.unpack_from("<I", b, table + field0)[0]
    struct.pack_into("<I", b, table + field0, version + 1)
    struct.pack_into("<Q", b, 56, 0)
    struct.pack_into("<Q", b, 56, xxhash.xxh64(bytes(b), seed=0).intdigest())
    return bytes(b), version


newer_b, schema = newer_schema(good)
newer = write_bytes("newer.osmi", newer_b)
trailing = len(good) + 4096

# --- checkpoints ------------------------------------------------------------------------------
raw = open(ckpt, "rb").read()
hlen = struct.unpack("<Q", raw[:8])[0]
header = json.loads(raw[8 : 8 + hlen])
payload = raw[8 + hlen :]


def write_checkpoint(name, hdr, data=payload):
    h = json.dumps(hdr).encode()
    h += b" " * (-len(h) % 8)
    return write_bytes(name, struct.pack("<Q", len(h)) + h + data)


conv_w = next(k for k, v in header.items() if k.endswith("conv.weight") and len(v.get("shape", [])) == 4)
linear_w = next(k for k, v in header.items() if k != "__metadata__" and len(v["shape"]) == 2 and
                v["shape"][0] != v["shape"][1] and v["dtype"] == "F32")
missing_h = dict(header)
del missing_h[conv_w]
missing = write_checkpoint("missing.safetensors", missing_h)
extra_h = dict(header)
extra_h["sbae.bogus.weight"] = {"dtype": "F32", "shape": [2], "data_offsets": [len(payload), len(payload) + 8]}
extra = write_checkpoint("extra.safetensors", extra_h, payload + b"\0" * 8)
shape_h = dict(header)
a, b = header[linear_w]["shape"]
shape_h[linear_w] = dict(header[linear_w], shape=[b, a])  # same bytes, transposed shape
misshaped = write_checkpoint("misshaped.safetensors", shape_h)
dtype_h = dict(header)
dtype_h[conv_w] = dict(header[conv_w], dtype="I32")  # same bytes, integer dtype
wrong_dtype = write_checkpoint("wrong_dtype.safetensors", dtype_h)
trunc_ckpt = write_bytes("truncated.safetensors", raw[: len(raw) - 1000])
out_osmi = p("out.osmi")
cs = header[conv_w]["shape"]

# --- images -----------------------------------------------------------------------------------
not_image = write_bytes("not_image.png", b"this is a text file, not a PNG" * 4)
empty_image = write_bytes("empty.png", b"")
grey = p("grey.png")
Image.fromarray(rng.integers(0, 256, (H, W), dtype=np.uint8), "L").save(grey)
grey_alpha = p("grey_alpha.png")
Image.fromarray(rng.integers(0, 256, (H, W, 2), dtype=np.uint8), "LA").save(grey_alpha)
with open(img, "rb") as f:
    png = f.read()
trunc_png = write_bytes("truncated.png", png[: len(png) // 2])  # libpng complains on stderr itself
deep = p("deep.png")
Image.fromarray(rng.integers(0, 65535, (H, W), dtype=np.uint16).astype(np.int32), "I").save(deep)

# --- point clouds -----------------------------------------------------------------------------


def write_ply(name, xyz, feats, drop=()):
    props = [c for c in "xyz" if c not in drop] + [f"f{j}" for j in range(feats.shape[1]) if f"f{j}" not in drop]
    cols = {c: xyz[:, i] for i, c in enumerate("xyz")}
    cols.update({f"f{j}": feats[:, j] for j in range(feats.shape[1])})
    head = ["ply", "format ascii 1.0", f"element vertex {len(xyz)}"] + [f"property float {c}" for c in props]
    lines = head + ["end_header"] + [" ".join(repr(float(cols[c][i])) for c in props) for i in range(len(xyz))]
    with open(p(name), "w") as f:
        f.write("\n".join(lines) + "\n")
    return p(name)


n_pts = 40
xyz = rng.standard_normal((n_pts, 3)).astype(np.float32)
feats = rng.standard_normal((n_pts, D_OS)).astype(np.float32)
good_ply = write_ply("good.ply", xyz, feats)
few_ply = write_ply("few.ply", xyz[: N_NEAR - 1], feats[: N_NEAR - 1])
nan_xyz = xyz.copy()
nan_xyz[7, 1] = np.nan
nan_xyz_ply = write_ply("nan_xyz.ply", nan_xyz, feats)
# The camera sits on point 3, so point 3 is one of the N_near nearest and its features are read.
cam = ",".join(repr(float(v)) for v in xyz[3])
nan_f = feats.copy()
nan_f[3, 2] = np.nan
nan_feat_ply = write_ply("nan_feat.ply", xyz, nan_f)
inf_f = feats.copy()
inf_f[3, 5] = np.inf
inf_feat_ply = write_ply("inf_feat.ply", xyz, inf_f)
no_feat_ply = write_ply("no_feat.ply", xyz, feats, drop=(f"f{D_OS - 1}",))
no_z_ply = write_ply("no_z.ply", xyz, feats, drop=("z",))


def cloud(ply, camera=cam):
    return run_args(**{"--ova": None, "--points": ply, "--camera": camera})


# --- the matrix: (argv, exact stderr line) ----------------------------------------------------
C = "osmi-convert"
cases = [
    # model files, through the three commands that load one
    (["info", truncated], f"osmi info: '{truncated}': file is truncated: header says {len(good)} bytes, file has {len(good) // 2}"),
    (["info", garbled], None),  # checksum values differ per build: checked by prefix below
    (["info", empty_model], f"osmi info: '{empty_model}': file is 0 bytes, smaller than the 64-byte header"),
    (["info", oversized], f"osmi info: '{oversized}': file has 4096 trailing bytes after the {len(good)} the header declares"),
    (["info", newer], f"osmi info: '{newer}': model schema version {schema + 1} is newer than this runtime's {schema}"),
    (["info", text_model], None),
    (["info", p("dir.osmi")], f"osmi info: '{p('dir.osmi')}' is not a regular file"),
    (["info", p("nope.osmi")], f"osmi info: cannot open '{p('nope.osmi')}': No such file or directory"),
    (run_args(**{"--model": truncated}), f"osmi run: '{truncated}': file is truncated: header says {len(good)} bytes, file has {len(good) // 2}"),
    (["bench", "--model", newer], f"osmi bench: '{newer}': model schema version {schema + 1} is newer than this runtime's {schema}"),
    # checkpoints
    ([C, "--weights", missing, "-o", out_osmi], f"osmi-convert: {missing}: checkpoint: missing {conv_w}"),
    ([C, "--weights", extra, "-o", out_osmi], f"osmi-convert: {extra}: checkpoint: unexpected sbae.bogus.weight"),
    ([C, "--weights", misshaped, "-o", out_osmi],
     f"osmi-convert: {misshaped}: checkpoint: {linear_w} has shape [{b},{a}], expected [{a},{b}]"),
    ([C, "--weights", wrong_dtype, "-o", out_osmi],
     f"osmi-convert: {wrong_dtype}: checkpoint: {conv_w} has dtype I32, expected F32, F16 or BF16"),
    ([C, "--weights", trunc_ckpt, "-o", out_osmi], None),
    # images
    (run_args(**{"--image": not_image}), f"osmi run: --image {not_image}: cannot read as a PNG or JPEG image"),
    (run_args(**{"--image": empty_image}), f"osmi run: --image {empty_image}: empty file, not an image"),
    (run_args(**{"--image": trunc_png}), f"osmi run: --image {trunc_png}: cannot read as a PNG or JPEG image"),
    (run_args(**{"--image": grey}), f"osmi run: --image {grey}: expected an RGB or RGBA image, got 1 channel(s)"),
    (run_args(**{"--image": grey_alpha}), f"osmi run: --image {grey_alpha}: expected an RGB or RGBA image, got 2 channel(s) (grey + alpha)"),
    (run_args(**{"--image": deep}), f"osmi run: --image {deep}: expected 8-bit channels, got 16-bit"),
    (run_args(**{"--seg": grey}), f"osmi run: --seg {grey}: expected an RGB or RGBA image, got 1 channel(s)"),
    (run_args(**{"--image": p("missing.png")}), f"osmi run: --image {p('missing.png')}: cannot open: No such file or directory"),
    # NaN / Inf features, named by their input
    (run_args(**{"--llp": bad_vector("llp_nan.npy", D_LLP, np.nan, 3)}),
     f"osmi run: --llp {p('llp_nan.npy')}: non-finite value at index 3"),
    (run_args(**{"--llp": bad_vector("llp_inf.npy", D_LLP, np.inf, 0)}),
     f"osmi run: --llp {p('llp_inf.npy')}: non-finite value at index 0"),
    (run_args(**{"--vci": bad_vector("vci_nan.npy", D_VCI, np.nan, D_VCI - 1)}),
     f"osmi run: --vci {p('vci_nan.npy')}: non-finite value at index {D_VCI - 1}"),
    (run_args(**{"--vci": bad_vector("vci_inf.npy", D_VCI, -np.inf, 5)}),
     f"osmi run: --vci {p('vci_inf.npy')}: non-finite value at index 5"),
    (run_args(**{"--ova": bad_vector("ova_nan.npy", (N_NEAR, D_OS), np.nan, 17)}),
     f"osmi run: --ova {p('ova_nan.npy')}: non-finite value at index 17"),
    (run_args(**{"--ova": bad_vector("ova_inf.npy", (N_NEAR, D_OS), np.inf, 79)}),
     f"osmi run: --ova {p('ova_inf.npy')}: non-finite value at index 79"),
    (cloud(nan_feat_ply), f"osmi run: --points {nan_feat_ply}: vertex 3 feature f2 is not finite"),
    (cloud(inf_feat_ply), f"osmi run: --points {inf_feat_ply}: vertex 3 feature f5 is not finite"),
    # point clouds
    (cloud(few_ply), f"osmi run: --points {few_ply}: cloud has {N_NEAR - 1} points, the model needs N_near = {N_NEAR}"),
    (cloud(nan_xyz_ply), f"osmi run: --points {nan_xyz_ply}: vertex 7 has a non-finite coordinate"),
    (cloud(no_feat_ply), f"osmi run: --points {no_feat_ply}: vertex element has no feature property 'f{D_OS - 1}' "
                         f"(the model needs f0..f{D_OS - 1})"),
    (cloud(no_z_ply), f"osmi run: --points {no_z_ply}: vertex element has no 'z' property"),
    # camera
    (cloud(good_ply, "1,2"), "osmi run: --camera: expected three numbers X,Y,Z, got '1,2'"),
    (cloud(good_ply, "1,2,3,4"), "osmi run: --camera: expected three numbers X,Y,Z, got '1,2,3,4'"),
    (cloud(good_ply, "a,b,c"), "osmi run: --camera: expected three numbers X,Y,Z, got 'a,b,c'"),
    (cloud(good_ply, "1,,3"), "osmi run: --camera: expected three numbers X,Y,Z, got '1,,3'"),
    (cloud(good_ply, "nan,0,0"), "osmi run: --camera: expected three numbers X,Y,Z, got 'nan,0,0'"),
    (cloud(good_ply, ""), "osmi run: --camera: expected three numbers X,Y,Z, got ''"),
    # CLI flags and numbers
    (run_args(**{"--bogus": "1"}), "osmi run: unknown flag --bogus"),
    (["bench", "--model", model, "--fast"], "osmi bench: unknown flag --fast"),
    (["info", model, "--verbose"], "osmi info: unknown flag --verbose"),
    ([C, "--weights", ckpt, "-o", out_osmi, "--bogus"], "osmi-convert: unknown flag '--bogus' (see --help)"),
    (run_args(**{"--threads": "0"}), "osmi run: --threads: 0 is out of range [1, 256]"),
    (run_args(**{"--threads": "-1"}), "osmi run: --threads: -1 is out of range [1, 256]"),
    (run_args(**{"--threads": "100000"}), "osmi run: --threads: 100000 is out of range [1, 256]"),
    (run_args(**{"--threads": "99999999999999999999"}), "osmi run: --threads: expected an integer, got '99999999999999999999'"),
    (run_args(**{"--threads": "two"}), "osmi run: --threads: expected an integer, got 'two'"),
    (run_args(**{"--budget-ms": "-1"}), "osmi run: --budget-ms: -1 is out of range [0, 1e+07]"),
    (run_args(**{"--budget-ms": "nan"}), "osmi run: --budget-ms: expected a finite number, got 'nan'"),
    (run_args(**{"--budget-ms": "inf"}), "osmi run: --budget-ms: expected a finite number, got 'inf'"),
    (run_args(**{"--device": "gpu"}), "osmi run: --device: expected cpu, cuda or auto, got 'gpu'"),
    (run_args(**{"--precision": "fp8"}), "osmi run: --precision: expected tf32 or fp32, got 'fp8'"),
    (["bench", "--model", model, "--device", "tpu"], "osmi bench: --device: expected cpu, cuda or auto, got 'tpu'"),
    (["bench", "--model", model, "--iters", "0"], "osmi bench: --iters: 0 is out of range [1, 10000000]"),
    (["bench", "--model", model, "--warmup", "-1"], "osmi bench: --warmup: -1 is out of range [0, 1000000]"),
    (["bench", "--model", model, "--rate", "-5"], "osmi bench: --rate: -5 is out of range [0, 100000]"),
    (["bench", "--model", model, "--rate", "0"], "osmi bench: --rate: must be > 0 Hz"),
    (["bench", "--model", model, "--threads", "0"], "osmi bench: --threads: 0 is out of range [1, 256]"),
    (["bench", "--model", model, "--budget-ms", "nan"], "osmi bench: --budget-ms: expected a finite number, got 'nan'"),
]

# Messages that embed build-specific values, or that this file does not own the wording of,
# are checked for their fixed part.
prefix_checks = {
    garbled: f"osmi info: '{garbled}': checksum mismatch: header 0x",
    text_model: f"osmi info: '{text_model}': ",
}
# Which tensor's range sticks out depends on the checkpoint's layout; the reason must be named.
convert_checks = {
    trunc_ckpt: f"osmi-convert: {trunc_ckpt}: tensor '",
}

show = os.environ.get("OSMI_PRINT_ACTUAL") == "1"
failures = 0
for argv, want in cases:
    exe = [convert] + argv[1:] if argv[0] == C else [osmi] + argv
    r = subprocess.run(exe, capture_output=True, text=True, timeout=120)
    lines = r.stderr.strip().splitlines()
    line = lines[0] if len(lines) == 1 else r.stderr.strip()
    if want is None:
        fixed = next((v for k, v in {**prefix_checks, **convert_checks}.items() if k in argv), None)
        ok_msg = fixed is not None and line.startswith(fixed) and len(line) > len(fixed)
        shown = f"{fixed}..."
    else:
        ok_msg = line == want
        shown = want
    ok = r.returncode > 0 and len(lines) == 1 and ok_msg
    if show or not ok:
        print(f"{'ok  ' if ok else 'FAIL'} rc={r.returncode} {' '.join(argv[:3])}\n     got:  {r.stderr.strip()!r}"
              f"\n     want: {shown!r}")
    failures += not ok
print(f"{len(cases) - failures}/{len(cases)} bad-input cases give their exact one-line error")
shutil.rmtree(tmp, ignore_errors=True) if not failures and not os.environ.get("OSMI_KEEP_TMP") else None
sys.exit(1 if failures else 0)
