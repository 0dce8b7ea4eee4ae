"""The sEMG signal chain: filters, MVC normalisation, sliding windows, time-domain features.

Offline and streaming forms give the same numbers; see the modules for units and shapes.
"""

from myoreach.signal.config import PreprocessConfig
from myoreach.signal.errors import SignalError
from myoreach.signal.features import (
    FEATURE_SETS,
    FEATURES,
    Feature,
    FeatureParams,
    WindowBatch,
    extract_features,
    feature_names,
    resolve_features,
)
from myoreach.signal.filters import design_bandpass, design_cleaning, design_envelope, design_notch
from myoreach.signal.normalisation import (
    DEFAULT_MVC_PERCENTILE,
    check_mvc,
    mvc_from_envelope,
    normalise,
)
from myoreach.signal.preprocess import Preprocessed, StreamingPreprocessor, preprocess
from myoreach.signal.signal_features import extract_signal_features, has_running_sum_form
from myoreach.signal.validation import validate_chunk
from myoreach.signal.windows import (
    DEFAULT_WINDOW_INCREMENT,
    DEFAULT_WINDOW_LENGTH,
    WindowBuffer,
    n_windows,
    sliding_windows,
    window_end_indices,
    window_labels,
)

__all__ = [
    "DEFAULT_MVC_PERCENTILE",
    "DEFAULT_WINDOW_INCREMENT",
    "DEFAULT_WINDOW_LENGTH",
    "FEATURES",
    "FEATURE_SETS",
    "Feature",
    "FeatureParams",
    "PreprocessConfig",
    "Preprocessed",
    "SignalError",
    "StreamingPreprocessor",
    "WindowBatch",
    "WindowBuffer",
    "check_mvc",
    "design_bandpass",
    "design_cleaning",
    "design_envelope",
    "design_notch",
    "extract_features",
    "extract_signal_features",
    "feature_names",
    "has_running_sum_form",
    "mvc_from_envelope",
    "n_windows",
    "normalise",
    "preprocess",
    "resolve_features",
    "sliding_windows",
    "validate_chunk",
    "window_end_indices",
    "window_labels",
]
