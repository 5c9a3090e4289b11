"""Compares osmi's XXH64 (output of xxh64_print) with Python's xxhash for lengths 0..200."""
import subprocess
import sys

import xxhash


def main() -> int:
    # argv[1:] is the printer command, with the cross emulator in front when there is one.
    out = subprocess.run(sys.argv[1:], check=True, capture_output=True, text=True).stdout
    bad = 0
    lines = out.split()
    pairs = list(zip(lines[0::2], lines[1::2]))
    for n_text, digest in pairs:
        n = int(n_text)
        data = bytes(((i * 31 + 7) & 0xFF) for i in range(n))
        want = "%016x" % xxhash.xxh64(data, seed=0).intdigest()
        if digest != want:
            print(f"length {n}: osmi {digest}, xxhash {want}")
            bad += 1
    if len(pairs) != 201:
        print(f"expected 201 digests, got {len(pairs)}")
        return 1
    print(f"{len(pairs) - bad}/{len(pairs)} digests match")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
