"""safetensors writer/reader (§6.3): round trip of every dtype, layout rules, rejection of bad files."""
import json
import os
import struct
import tempfile
import unittest

import numpy as np
import torch

import osmi_test_util  # noqa: F401
from safetensors_io import SafetensorsError, load_file, read_header, save_file


def sample_tensors():
    g = torch.Generator().manual_seed(0)
    return {
        "a.f32": torch.randn(3, 4, generator=g),
        "b.f16": torch.randn(5, generator=g).half(),
        "c.bf16": torch.randn(2, 3, generator=g).bfloat16(),
        "d.i64": torch.tensor(0, dtype=torch.int64),
        "e.f64": torch.randn(2, 2, 2, generator=g).double(),
        "f.u8": torch.arange(7, dtype=torch.uint8),
        "g.empty": torch.zeros(0, 3),
    }


class RoundTripTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.path = os.path.join(self.tmp.name, "t.safetensors")

    def tearDown(self):
        self.tmp.cleanup()

    def test_round_trip_all_dtypes(self):
        src = sample_tensors()
        save_file(dict(src), self.path, {"config": "{\"H\": 64}"})
        got, meta = load_file(self.path)
        self.assertEqual(meta, {"config": "{\"H\": 64}"})
        self.assertEqual(set(got), set(src))
        for k, v in src.items():
            self.assertEqual(got[k].dtype, v.dtype, k)
            self.assertEqual(got[k].shape, v.shape, k)
            self.assertTrue(torch.equal(got[k], v), k)

    def test_numpy_arrays_are_accepted(self):
        arr = np.arange(6, dtype=np.float64).reshape(2, 3)
        given = {"n": arr}
        save_file(given, self.path)
        got, meta = load_file(self.path)
        self.assertIs(given["n"], arr)  # the caller's dict is left alone
        self.assertEqual(meta, {})
        np.testing.assert_array_equal(got["n"].numpy(), arr)

    def test_dtype_override_casts(self):
        save_file({"w": torch.tensor([1.5, -2.25, 3.0])}, self.path, dtypes={"w": "BF16"})
        got, _ = load_file(self.path)
        self.assertEqual(got["w"].dtype, torch.bfloat16)
        self.assertEqual(got["w"].float().tolist(), [1.5, -2.25, 3.0])

    def test_layout(self):
        save_file(sample_tensors(), self.path, {"config": "x"})
        with open(self.path, "rb") as fh:
            (n,) = struct.unpack("<Q", fh.read(8))
            header = fh.read(n)
        self.assertEqual((8 + n) % 8, 0)                       # data section is 8-aligned
        self.assertEqual(header.rstrip(b" "), header.rstrip())  # padding is spaces only
        entries = json.loads(header)
        self.assertEqual(entries["__metadata__"], {"config": "x"})
        self.assertEqual(entries["d.i64"]["shape"], [])
        sizes = {"F64": 8, "I64": 8, "F32": 4, "F16": 2, "BF16": 2, "U8": 1}
        for k, e in entries.items():
            if k != "__metadata__":
                self.assertEqual(e["data_offsets"][0] % sizes[e["dtype"]], 0, k)  # naturally aligned
        # little-endian raw bytes
        with open(self.path, "rb") as fh:
            raw = fh.read()
        a = entries["a.f32"]["data_offsets"]
        want = sample_tensors()["a.f32"].numpy().astype("<f4").tobytes()
        self.assertEqual(raw[8 + n + a[0]: 8 + n + a[1]], want)


class RejectionTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.good = os.path.join(self.tmp.name, "good.safetensors")
        save_file(sample_tensors(), self.good, {"config": "{}"})
        with open(self.good, "rb") as fh:
            self.raw = fh.read()
        (self.n,) = struct.unpack("<Q", self.raw[:8])

    def tearDown(self):
        self.tmp.cleanup()

    def write(self, data):
        path = os.path.join(self.tmp.name, "bad.safetensors")
        with open(path, "wb") as fh:
            fh.write(data)
        return path

    def with_header(self, header: dict, data: bytes):
        blob = json.dumps(header).encode()
        return self.write(struct.pack("<Q", len(blob)) + blob + data)

    def rejects(self, path, pattern):
        with self.assertRaisesRegex(SafetensorsError, pattern) as ctx:
            load_file(path)
        self.assertNotIn("\n", str(ctx.exception))

    def test_truncated_files(self):
        self.rejects(self.write(self.raw[:5]), "too short")
        self.rejects(self.write(self.raw[:8 + self.n // 2]), "header length .* exceeds the file")
        self.rejects(self.write(self.raw[:-3]), "outside the .*data section|tensors cover")

    def test_header_length_past_end(self):
        self.rejects(self.write(struct.pack("<Q", 1 << 40) + self.raw[8:]), "exceeds the file")

    def test_garbled_header(self):
        garbled = bytearray(self.raw)
        garbled[8:12] = b"\xff\xfe{]"
        self.rejects(self.write(bytes(garbled)), "not valid UTF-8 JSON")
        self.rejects(self.with_header([1, 2], b""), "not a JSON object")

    def test_bad_entries(self):
        four = b"\0" * 4
        self.rejects(self.with_header({"x": {"dtype": "F8", "shape": [1], "data_offsets": [0, 1]}}, b"\0"),
                     "unsupported dtype")
        self.rejects(self.with_header({"x": {"dtype": "F32", "shape": [2], "data_offsets": [0, 4]}}, four),
                     "do not match shape")
        self.rejects(self.with_header({"x": {"dtype": "F32", "shape": [1], "data_offsets": [0, 8]}}, four),
                     "outside the 4-byte data section")
        self.rejects(self.with_header({"x": {"dtype": "F32", "shape": [-1], "data_offsets": [0, 4]}}, four),
                     "bad shape")
        self.rejects(self.with_header({"x": {"dtype": "F32", "shape": [1]}}, four), "needs exactly")
        self.rejects(self.with_header({"x": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]},
                                       "y": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}}, b"\0" * 8),
                     "overlap or gap")
        self.rejects(self.with_header({"x": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}}, b"\0" * 6),
                     "tensors cover 4")
        self.rejects(self.with_header({"__metadata__": {"config": 3}}, b""), "__metadata__")

    def test_duplicate_keys_nul_and_bom(self):
        t = '"x": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}'
        for blob, pattern in (("{" + t + ", " + t + "}", "header has the key 'x' twice"),
                              ("{" + t + "}\0junk", "not valid UTF-8 JSON"),
                              ("\ufeff{" + t + "}", "not valid UTF-8 JSON")):
            raw = blob.encode()
            self.rejects(self.write(struct.pack("<Q", len(raw)) + raw + b"\0" * 4), pattern)

    def test_missing_file(self):
        self.rejects(os.path.join(self.tmp.name, "nope.safetensors"), "No such file")

    def test_read_header_of_good_file(self):
        entries, meta, start, length = read_header(self.good)
        self.assertEqual(start, 8 + self.n)
        self.assertEqual(length, len(self.raw) - start)
        self.assertEqual(meta, {"config": "{}"})
        self.assertEqual(entries["b.f16"]["dtype"], "F16")


if __name__ == "__main__":
    unittest.main()
