"""Bit-exact comparison of two reference pickles (floats compared by their bits, so -0.0 != 0.0)."""

import pickle
import struct
import sys


def canon(x):
    if isinstance(x, float):
        return ("f", struct.pack("<d", x))
    if isinstance(x, bool | int | str | bytes) or x is None:
        return (type(x).__name__, x)
    if isinstance(x, dict):
        return ("d", tuple((canon(k), canon(v)) for k, v in x.items()))
    if isinstance(x, list | tuple):
        return ("l", tuple(canon(v) for v in x))
    if type(x).__module__ == "numpy":
        return ("np", type(x).__name__, x.tobytes())
    raise TypeError(type(x))


with open(sys.argv[1], "rb") as fa, open(sys.argv[2], "rb") as fb:
    a, b = pickle.load(fa), pickle.load(fb)
assert a.keys() == b.keys()
bad = 0
for k in a:
    if canon(a[k]) != canon(b[k]):
        bad += 1
        ra, rb = a[k], b[k]
        for i, (sa, sb) in enumerate(zip(ra["steps"], rb["steps"], strict=False)):
            if canon(sa) != canon(sb):
                print(k, "step", i, {f: (sa[f], sb[f]) for f in sa if canon(sa[f]) != canon(sb[f])})
                break
        else:
            print(
                k,
                "differs (reset/pred/len)",
                canon(ra["reset"]) == canon(rb["reset"]),
                canon(ra["pred"]) == canon(rb["pred"]),
                len(ra["steps"]),
                len(rb["steps"]),
            )
n = sum(len(v["steps"]) for v in a.values())
p = sum(len(v["pred"]) for v in a.values())
print(f"{len(a)} episodes, {n} steps, {p} predictions; {bad} differ (bit-exact)")
sys.exit(1 if bad else 0)
