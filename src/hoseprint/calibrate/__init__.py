"""Calibration: fit the ``"calibrated"`` model's per-section parameters to measured poses.

- :mod:`~hoseprint.calibrate.measurements`: the measurement CSV (:class:`Measurements`);
- :mod:`~hoseprint.calibrate.prediction`: a model's errors on measurements;
- :mod:`~hoseprint.calibrate.fit`: the least-squares fit (:func:`fit`, :func:`calibrate_file`);
- :mod:`~hoseprint.calibrate.twin_demo`: the fit demonstrated on mechanics-twin poses.

What the data can identify, the file format and the numbers: ``docs/calibration.md``.
"""

from hoseprint.calibrate.fit import CalibrationResult, calibrate_file, fit
from hoseprint.calibrate.measurements import (
    AXIS_COLUMNS,
    AXIS_NORM_TOLERANCE,
    ID_COLUMN,
    POSITION_COLUMNS,
    MeasurementFileError,
    Measurements,
    read_measurements,
    write_measurements,
)
from hoseprint.calibrate.prediction import PredictionErrors, prediction_errors
from hoseprint.calibrate.twin_demo import (
    HoldoutRow,
    TwinCalibrationReport,
    TwinMeasurementError,
    TwinSamples,
    generate_twin_measurements,
    twin_calibration_demo,
)

__all__ = [
    "AXIS_COLUMNS",
    "AXIS_NORM_TOLERANCE",
    "ID_COLUMN",
    "POSITION_COLUMNS",
    "CalibrationResult",
    "HoldoutRow",
    "MeasurementFileError",
    "Measurements",
    "PredictionErrors",
    "TwinCalibrationReport",
    "TwinMeasurementError",
    "TwinSamples",
    "calibrate_file",
    "fit",
    "generate_twin_measurements",
    "prediction_errors",
    "read_measurements",
    "twin_calibration_demo",
    "write_measurements",
]
