"""Mining Φ_mob: demonstrations, counterfactual negatives, evolutionary STL fitting, conformal
thresholds (the paper's first contribution)."""
