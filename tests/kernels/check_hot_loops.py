#!/usr/bin/python3
"""No vector register is stored to the stack inside a GEMM micro-kernel's k loop.

Why: a micro-kernel keeps its accumulator tile in an array (acc[MR][NP]). If any loop over that
array is not fully unrolled, GCC gives the array a memory home and then stores every accumulator
on every k step of the main loop as well. The results stay exactly right, so no numeric test can
see it, but the AVX2 kernel ran 1.45x slower that way (12 extra stores per 12 FMAs) until this
check existed. This test disassembles the kernels library and, for every micro-kernel (the
`...Kernel<MR, NP>::run` and `neon_full<MR>` instantiations, plus any name given with --also),
finds its innermost loop that contains an FMA and counts stack stores in it.

With --whole-body SUBSTRING, the kernels whose names contain it must store no vector register to
the stack anywhere, k loop or not. The AVX-512 kernels kept their k loops clean but copied all 24
accumulators to the stack on entry and reloaded them for the epilogue (the epilogue's loops over
the 16-column panels were not unrolled): with kc = 27 (DarkNet's first conv) that prologue and
epilogue were most of each call.

With --packed SUBSTRING, every function whose name contains it must do packed (SIMD) float
adds or subtracts, and at least one such function must exist. The Winograd input transform's
column part was written with block-scope restrict pointers that GCC ignored, and it ran one
float at a time (half of the transform's time, found with perf); it is checked this way now.

    check_hot_loops.py LIBRARY.a [--objdump OBJDUMP] [--max-stores N] [--also SUBSTRING ...]
                                 [--skip SUBSTRING ...] [--whole-body SUBSTRING ...]
                                 [--packed SUBSTRING ...]

Exit 0 when every selected k loop has at most N (default 0; NEON 6x16 uses 28 of 32 registers
and may spill one or two, so its build passes --max-stores 2) stack stores; 1 otherwise, with one
line per offender. A library in which no micro-kernel is found fails too (the check would be
vacuous).
"""
import argparse
import re
import subprocess
import sys

JUMP = re.compile(r"\s*([0-9a-f]+):\s*(?:j\w+|b\.\w+|b|cbnz|cbz|tbnz|tbz)\s+"
                  r"(?:[wx]\d+,\s*)?(?:#0x[0-9a-f]+,\s*|#\d+,\s*)?([0-9a-f]+)\b")
ADDR = re.compile(r"\s*([0-9a-f]+):")
FMA = ("vfmadd", "fmla", "vfma.f32", "vmla.f32")
STACK_STORE = [re.compile(r"vmov(?:aps|ups)\s+%[xyz]mm\d+,.*\((?:%rbp|%rsp)\)"),
               re.compile(r"\bstr\s+q\d+, \[sp"), re.compile(r"\bstp\s+q\d+, q\d+, \[sp"),
               re.compile(r"\bvst1\.\d+\s+\{.*\}, \[sp"), re.compile(r"\bvstr\s+d\d+, \[sp")]
# Packed single-precision add/sub: SSE/AVX (xmm, ymm, zmm), aarch64 NEON (v.4s), armhf NEON (q).
PACKED_ADD = re.compile(r"\bv?(?:add|sub)ps\s|\bf(?:add|sub)\s+v\d+\.4s|\bv(?:add|sub)\.f32\s+q\d+")


def innermost_fma_loop_stores(body_lines):
    """Stack stores in the shortest backward-branch loop whose body holds an FMA; None if none."""
    index = {}
    for i, line in enumerate(body_lines):
        m = ADDR.match(line)
        if m:
            index[int(m.group(1), 16)] = i
    best = None
    for i, line in enumerate(body_lines):
        m = JUMP.match(line)
        if not m:
            continue
        start = index.get(int(m.group(2), 16))
        if start is None or start >= i:
            continue
        loop = body_lines[start:i + 1]
        if not any(f in l for l in loop for f in FMA):
            continue
        if best is None or len(loop) < best[0]:
            best = (len(loop), sum(1 for l in loop if any(p.search(l) for p in STACK_STORE)))
    return None if best is None else best[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("library")
    ap.add_argument("--objdump", default="objdump")
    ap.add_argument("--max-stores", type=int, default=0)
    ap.add_argument("--also", nargs="*", default=[])
    ap.add_argument("--skip", nargs="*", default=[], help="names containing these are not checked")
    ap.add_argument("--whole-body", nargs="*", default=[],
                    help="kernels containing these may store no vector register to the stack at all")
    ap.add_argument("--packed", nargs="*", default=[],
                    help="functions containing these must use packed float adds/subtracts")
    a = ap.parse_args()
    try:
        out = subprocess.run([a.objdump, "-d", "--no-show-raw-insn", "-C", a.library], capture_output=True,
                             text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        print(f"check_hot_loops: cannot disassemble {a.library}: {exc}", file=sys.stderr)
        return 1

    def selected(name):
        if any(s in name for s in a.skip):
            return False
        return (("Kernel<" in name and "::run(" in name) or "neon_full<" in name
                or any(s in name for s in a.also))

    checked, bad = 0, []
    packed_found = {s: 0 for s in a.packed}
    for chunk in re.split(r"\n(?=[0-9a-f]+ <)", out):
        m = re.match(r"[0-9a-f]+ <(.*)>:", chunk)
        for s in a.packed:
            if m and s in m.group(1):
                packed_found[s] += 1
                if not PACKED_ADD.search(chunk):
                    bad.append(f"no packed float add/sub in {m.group(1)} (the loop runs one float at a time)")
        if not m or not selected(m.group(1)):
            continue
        stores = innermost_fma_loop_stores(chunk.splitlines()[1:])
        if stores is None:
            continue  # a dispatcher wrapper (e.g. NeonKernel::run calling neon_full): no FMA loop of its own
        checked += 1
        if stores > a.max_stores:
            bad.append(f"{stores} stack stores in the k loop of {m.group(1)}")
        if any(s in m.group(1) for s in a.whole_body):
            body = sum(1 for l in chunk.splitlines() if any(p.search(l) for p in STACK_STORE))
            if body:
                bad.append(f"{body} vector stack stores in the body of {m.group(1)}")
    for s, n in packed_found.items():
        if n == 0:
            bad.append(f"no function named like {s!r} found for --packed")
    for line in bad:
        print(line)
    if checked == 0:
        print(f"check_hot_loops: no micro-kernel with an FMA loop found in {a.library}")
        return 1
    print(f"check_hot_loops: {checked} micro-kernels checked, {len(bad)} over {a.max_stores} stack stores")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
