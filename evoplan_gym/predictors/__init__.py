"""Predictors that make an env shieldable without hand-writing ``predict_signals``.

- :class:`SnapshotPredictor`: a wrapper that copies the simulator and steps the copy, for any env
  whose state can be copied (most pure-Python simulators, e.g. highway-env);
- :func:`highway_signals`: the signal extractor for stock highway-env envs;
- :class:`LearnedPredictor`: for envs that cannot be copied, an MLP fitted to rollouts
  (:func:`fit_signal_model`; ``evoplan fit-predictor``), collected (:func:`collect_rollouts`)
  or logged (:func:`load_rollouts`), its predictions bounded per signal (:func:`calibrate_bounds`);
- :func:`measure_prediction_error`: how far any env's predictor is from what stepping reports.
"""

from evoplan_gym._lazy import lazy_exports

__all__ = [
    "FitReport",
    "LearnedPredictor",
    "PredictionErrorReport",
    "Rollout",
    "SignalBounds",
    "SignalExtractor",
    "SignalModel",
    "SnapshotPredictor",
    "calibrate_bounds",
    "collect_rollouts",
    "fit_signal_model",
    "highway_signals",
    "load_rollouts",
    "measure_prediction_error",
    "safe_directions",
    "save_rollouts",
]

# Lazy (PEP 562), so that ``evoplan --help`` (which imports this package's cli) loads no
# gymnasium or torch.
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "PredictionErrorReport": "evoplan_gym.predictors.error",
        "measure_prediction_error": "evoplan_gym.predictors.error",
        "highway_signals": "evoplan_gym.predictors.highway",
        "FitReport": "evoplan_gym.predictors.learned",
        "SignalBounds": "evoplan_gym.predictors.learned",
        "calibrate_bounds": "evoplan_gym.predictors.learned",
        "safe_directions": "evoplan_gym.predictors.learned",
        "LearnedPredictor": "evoplan_gym.predictors.learned",
        "SignalModel": "evoplan_gym.predictors.learned",
        "fit_signal_model": "evoplan_gym.predictors.learned",
        "Rollout": "evoplan_gym.predictors.rollouts",
        "collect_rollouts": "evoplan_gym.predictors.rollouts",
        "load_rollouts": "evoplan_gym.predictors.rollouts",
        "save_rollouts": "evoplan_gym.predictors.rollouts",
        "SignalExtractor": "evoplan_gym.predictors.snapshot",
        "SnapshotPredictor": "evoplan_gym.predictors.snapshot",
    },
)
