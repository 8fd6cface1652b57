"""Fit for use of a shipped mined formula on fit-for-use corpora (the plain expert's episodes).

Share of each corpus's no-contact episodes that satisfy the formula, overall and per group (a
Driving layout), as ``evoplan mine`` reports it for its ``validation`` corpus; used to check a
formula against an expert that changed after it was mined.

Usage::

    python benchmarks/mining_fit_for_use.py --formula configs/formulas/driving_mined.stl \\
        --corpus results/mining_demos/driving_eval.npz \\
        results/mining_demos/driving_eval_predictor_fix.npz \\
        --out results/mining_driving_fit_predictor_fix.json
"""

from __future__ import annotations

import argparse
import json
import sys

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.formula_file import read_formula_file
from evoplan_gym.mining import Demonstrations
from evoplan_gym.mining.run import validation_rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--formula", required=True, help="a .stl formula file")
    parser.add_argument("--corpus", nargs="+", required=True, help="fit-for-use corpora")
    parser.add_argument("--out", required=True, help="JSON file to write")
    args = parser.parse_args()
    formula = read_formula_file(args.formula).formula
    out = {
        "formula": args.formula,
        "corpora": {
            path: validation_rates(formula, Demonstrations.load(path)) for path in args.corpus
        },
        "command": "python " + " ".join(sys.argv),
    }
    for path, rates in out["corpora"].items():
        groups = ", ".join(f"{k} {v['satisfied']:.1%}" for k, v in rates["by_group"].items())
        print(f"{path}: {rates['satisfied']:.1%} of {rates['episodes_no_contact']} ({groups})")
    atomic_write(args.out, json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
