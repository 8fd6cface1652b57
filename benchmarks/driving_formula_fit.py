"""Fit for use of the shipped Driving formulas: the share of the plain expert's eval-route
episodes (both layouts, no contact) that satisfy each, from the mining's validation corpus.

A shield formula the expert breaks would veto the expert; the bar is at least 95%.

    python benchmarks/driving_formula_fit.py

Writes ``results/driving_formula_fit.json``.
"""

from __future__ import annotations

from evoplan_gym.eval.report import write_json
from evoplan_gym.formula_file import as_formula
from evoplan_gym.mining.demonstrations import Demonstrations
from evoplan_gym.mining.run import validation_rates

CORPUS = "results/mining_demos/driving_eval.npz"
FORMULAS = ("driving_rules", "driving_rules_strict", "driving_mined")


def main() -> None:
    demos = Demonstrations.load(CORPUS)
    report = {"corpus": CORPUS, "formulas": {}}
    for name in FORMULAS:
        rates = validation_rates(as_formula(name), demos)
        report["formulas"][name] = rates
        print(f"{name}: {rates['satisfied']:.1%} of {rates['episodes_no_contact']} episodes")
    write_json(report, "results/driving_formula_fit.json")


if __name__ == "__main__":
    main()
