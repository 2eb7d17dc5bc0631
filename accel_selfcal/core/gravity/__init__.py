"""Gravity-sphere calibration: a posterior estimator over every offset and gain.

The still ("passive") windows of the paper's activity detector each give one robust vector
in raw units. On the 1 g sphere their calibrated norm must be 1. Every offset and every
sensitivity (6 values) is estimated from that, under a Gaussian prior whose width comes from
where the prior came from (:mod:`accel_selfcal.core.priors`: datasheet, factory ``K``,
saved calibration). Nothing is pinned: what the data does not determine stays near the
prior, and the posterior standard deviation of each parameter says how much was learned.

- Batch (:func:`calibrate_gravity`, :func:`fit_bins`): windows are summed into a bounded
  set of direction bins; the maximum a posteriori estimate by damped Gauss-Newton with
  Huber weights; the posterior covariance by Laplace's approximation (inverse Hessian),
  with a noise model per bin (window noise over the count plus a model-error floor,
  inflated by the reduced chi-square when the residuals say the floor is too small). The
  still windows' norm band is judged under the prior's mean, then again under the fit.
- Streaming (:class:`GravityLearner`): the same bins, each forgetting with a time
  constant set by the drift spec, refitted by the batch MAP now and then; an extended
  Kalman filter over the 6 values (one still window's norm per update, random-walk
  process noise) tracks between refits and is reset to each refit's posterior.

Refusal is only for data that contradicts the model (still windows that lie on no
ellipsoid the prior allows), never for data that is merely thin. See docs/gravity.md
and docs/algorithm.md section 8 for the math and the measured results.

References
----------
van Hees V. T. et al. (2014), Autocalibration of accelerometer data for free-living
physical activity assessment using local gravity and temperature. J. Appl. Physiol. 117.
Gietzelt M. et al. (2008), Automatic self-calibration of body worn triaxial-accelerometers
for application in healthcare. Pervasive Health.
"""
# A package of one concept a file (issue 29): bins, the sphere model, the batch fit, the
# published posterior, the batch calibration of a recording, the streaming learner.
# Everything that was importable from ``accel_selfcal.core.gravity`` still is.
from accel_selfcal.core.gravity.bins import (  # noqa: F401
    BIN_OUTLIER_G, BinSet, direction_bin, direction_bin_one)
from accel_selfcal.core.gravity.model import (  # noqa: F401
    CROSS_AXIS_STD, MODEL_NOISE_G, WINDOW_NOISE_G, _AXIS_NAMES, _full, _residuals,
    bin_noise_var)
from accel_selfcal.core.gravity.posterior import (  # noqa: F401
    _as_prior, bins_error, calibration_error, posterior_info)
from accel_selfcal.core.gravity.fit import (  # noqa: F401
    CHI2_MIN_BINS, CONTRADICTION_RMS_G, CONTRADICTION_SIGMAS, HORIZONTAL_G, HUBER_SIGMAS,
    PROFILE_CUTOFF, PROFILE_HALF_WIDTH, PROFILE_POINTS, _contradiction, _horizontal_axis, _map_fit,
    _noise_scale, _profile, fit_bins, posterior_covariance)
from accel_selfcal.core.gravity.batch import (  # noqa: F401
    BAND_REFITS, _fit_windows, _in_band, calibrate_gravity)
from accel_selfcal.core.gravity.streaming import (  # noqa: F401
    DRIFT_GAIN, DRIFT_OFFSET_G, FIRST_REFIT_WINDOWS, FULL_REFIT_EARLY, FULL_REFIT_WINDOWS,
    INNOVATION_GATE, QUICK_REFIT_ITERATIONS, QUICK_REFIT_WINDOWS, REFIT_MIN_GAP,
    GravityLearner, _FadingBins, _STATE_VERSION)
# The still-window front end lives in core/windows.py; re-exported here for callers.
from accel_selfcal.core.windows import (  # noqa: F401
    NORM_BAND_G, midmean, passive_windows, robust_vectors, still_vectors)
