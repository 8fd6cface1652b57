"""Predictors that make an env shieldable without hand-writing ``predict_signals``.

- :class:`SnapshotPredictor`: a wrapper that copies the simulator and steps the copy, for any env
  whose state can be copied (most pure-Python simulators, e.g. highway-env);
- :func:`highway_signals`: the signal extractor for stock highway-env envs;
- :class:`LearnedPredictor`: for envs that cannot be copied, an MLP fitted to rollouts
  (:func:`fit_signal_model`);
- :func:`measure_prediction_error`: how far any env's predictor is from what stepping reports.
"""

from evoplan_gym.predictors.error import PredictionErrorReport, measure_prediction_error
from evoplan_gym.predictors.highway import highway_signals
from evoplan_gym.predictors.learned import LearnedPredictor, SignalModel, fit_signal_model
from evoplan_gym.predictors.snapshot import SignalExtractor, SnapshotPredictor

__all__ = [
    "LearnedPredictor",
    "PredictionErrorReport",
    "SignalExtractor",
    "SignalModel",
    "SnapshotPredictor",
    "fit_signal_model",
    "highway_signals",
    "measure_prediction_error",
]
