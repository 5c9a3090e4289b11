"""The offline text-embedding provider "osmi-hash-v1" (runtime/include/osmi/text_embedder.h has
the definition): hashed unigram + bigram features with random signs, unit-normalised. It stands
in for GPT-3.5/GPT-4V + ada-002 in the demo model, identically in training (here) and in the C++
runtime (HashTextEmbedder), so `osmi run --instruction "..."` needs no .npy files.
Pure Python + numpy; bit-identical to the C++ version (tests/tools/test_text_embedder.py)."""
import numpy as np

NAME = "osmi-hash-v1"
_FNV_OFFSET = 0xCBF29CE484222325
_FNV_PRIME = 0x100000001B3
_MASK = (1 << 64) - 1


def _token_byte(c: int) -> bool:
    return (97 <= c <= 122) or (65 <= c <= 90) or (48 <= c <= 57) or c >= 0x80


def tokenize(text: str):
    data = text.encode("utf-8")
    toks, cur = [], bytearray()
    for c in data:
        if _token_byte(c):
            cur.append(c + 32 if 65 <= c <= 90 else c)
        elif cur:
            toks.append(bytes(cur))
            cur = bytearray()
    if cur:
        toks.append(bytes(cur))
    return toks


def _fnv1a(data: bytes) -> int:
    h = _FNV_OFFSET
    for c in data:
        h ^= c
        h = (h * _FNV_PRIME) & _MASK
    return h


def embed(text: str, dim: int) -> np.ndarray:
    """float32 [dim], unit L2 norm. Raises ValueError for a text with no words."""
    toks = tokenize(text)
    if not toks:
        raise ValueError("text has no words to embed")
    acc = np.zeros(dim, np.float32)
    feats = []
    for i, t in enumerate(toks):
        feats.append(b"u:" + t)
        if i > 0:
            feats.append(b"b:" + toks[i - 1] + b" " + t)
    for f in feats:
        h = _fnv1a(f)
        acc[h % dim] += -1.0 if (h >> 32) & 1 else 1.0
    ss = float(np.sum(acc.astype(np.float64) ** 2))
    if ss == 0.0:
        raise ValueError("text embedding is all zero (features cancelled)")
    return (acc.astype(np.float64) * (1.0 / np.sqrt(ss))).astype(np.float32)
