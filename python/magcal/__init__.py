# SPDX-License-Identifier: Apache-2.0
"""magcal for Python: in-flight magnetometer calibration from numpy and pandas.

The same C code as the flight library and ``host_sim``, built into this
package (python/CMakeLists.txt):

- :func:`calibrate` - host_sim's replay engine on a CSV log, a DataFrame or
  arrays: estimate, sigmas, covariance, verdicts, residuals, per-sample
  estimates; ``Result.to_json()`` is ``summary.json``. Options are those of
  ``host_sim replay`` (:func:`replay_help`).
- :func:`calibrate_many` - many logs in parallel processes.
- :class:`Filter`, :class:`Q31Filter` - ``magcal_step`` and
  ``magcal_q31_step`` with numpy in and out; :class:`Status` - the status codes.
- :func:`igrf` - IGRF-14, vectorised.
- :mod:`magcal.plots` - the replay figures and diagnostics (matplotlib).

See docs/python.md in the repository.
"""
from ._filter import Estimate, Filter, Q31Filter, Status, StepResult, config_default, q31_config_default
from ._igrf import IGRFField, decimal_year, igrf
from ._replay import Result, calibrate, calibrate_many, option_names, replay_help, to_args

from . import _magcal

#: The version of the C library built into the package (magcal_version()); the
#: package has the same version (python/pyproject.toml reads CMakeLists.txt).
__version__ = _magcal.version()

__all__ = ["calibrate", "calibrate_many", "Result", "replay_help", "option_names", "to_args", "Filter",
           "Q31Filter", "Status", "StepResult", "Estimate", "config_default", "q31_config_default", "igrf",
           "IGRFField", "decimal_year"]
