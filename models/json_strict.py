"""json object_pairs_hook that refuses a key given twice in one object (Python's json keeps the
last one silently), as the C++ readers do (models/graph/json_strict.h)."""
from typing import Callable


def unique_keys(error: Callable[[str], Exception]):
    """Hook for json.load(s)(..., object_pairs_hook=...); raises error(key) on a duplicate."""
    def hook(pairs):
        out = {}
        for k, v in pairs:
            if k in out:
                raise error(k)
            out[k] = v
        return out
    return hook
