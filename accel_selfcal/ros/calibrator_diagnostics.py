"""The calibrator's two statuses, ``<node>: calibration`` and ``<node>: input``, as values.

Plain functions of what the node knows (the map in force, the pipeline's stats, the
counters, the rates of this period): the values in the units the topics use (the map and
its sd in input units, ``offset_sd_g`` in g, ``gain_sd`` relative), the level and the
message. ros/diagnostics.py names and serializes statuses as diagnostic_updater does.
"""
import numpy as np

from accel_selfcal.core.priors import prior_for
from accel_selfcal.ros.diagnostics import ERROR, format_value, frequency_level, OK, WARN


def flatten(mapping, prefix=''):
    """Yield ``(dotted.key, value)`` for a nested dict (diagnostics key/value pairs).

    >>> list(flatten({'a': 1, 'b': {'c': 2}}))
    [('a', 1), ('b.c', 2)]
    """
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            yield from flatten(value, name + '.')
        else:
            yield name, value


def posterior_sd_values(cal):
    """Return the diagnostics keys of the map's posterior standard deviations (issue 10).

    ``offset_sd`` / ``sensitivity_sd`` in input units (like ``offset``/``sensitivity``),
    ``offset_sd_g`` and ``gain_sd`` (relative); for a map without a posterior (the
    paper's method, the prior in warm-up) the spread its source gives (core/priors.py).
    """
    info = cal.info or {}
    if 'offset_sd_counts' in info:
        off, sens = info['offset_sd_counts'], info['sensitivity_sd_counts']
    else:
        std = prior_for(cal).std
        off, sens = std[:3].tolist(), std[3:].tolist()
    scale = np.abs(cal.sensitivity)
    return {'offset_sd': [float(v) for v in off], 'sensitivity_sd': [float(v) for v in sens],
            'offset_sd_g': (np.asarray(off) / scale).tolist(),
            'gain_sd': (np.asarray(sens) / scale).tolist(),
            'sd_source': 'posterior' if 'offset_sd_counts' in info else 'prior'}


def map_diagnostics(cal):
    """Return a map's diagnostics values, formatted (once per map, not per period)."""
    values = {'offset': cal.offset.tolist(), 'sensitivity': cal.sensitivity.tolist()}
    if cal.identified is not None:
        values['identified_axes'] = list(cal.identified)
    values.update(posterior_sd_values(cal))
    return {key: format_value(value) for key, value in values.items()}


class MapValues:
    """A map's :func:`map_diagnostics`, computed once per map (the map object in force)."""

    def __init__(self):
        self._cached = (None, None)

    def of(self, cal):
        """Return ``map_diagnostics(cal)``, from the cache when ``cal`` is the last map."""
        if self._cached[0] is not cal:
            self._cached = (cal, map_diagnostics(cal))
        return self._cached[1]


def calibration_values(config, stats, cal, by_map, state_values, *, prior_source,
                       window_seconds, rate_hz, input_units, sensor_profile):
    """Return the ``calibration`` status's values, in the order they are shown.

    ``config`` is the PipelineConfig in force, ``stats`` the pipeline's ``stats()``,
    ``cal`` the map in force and ``by_map`` its :func:`map_diagnostics`; ``state_values``
    the state file's (CalibratorState.values); ``rate_hz`` the rate measured from the
    stamps (None: not measured).
    """
    values = {'method': config.method, 'applied': stats.get('applied', cal.method),
              'offset': by_map['offset'], 'sensitivity': by_map['sensitivity'],
              'prior_source': prior_source,
              'past_warmup': bool(stats.get('warmup_done', False)),
              'warmup_windows': config.warmup_windows,
              'gravity_warmup_windows': config.gravity_warmup_windows,
              'window_size': config.window_size,
              'window_seconds': window_seconds,
              'rate_from_stamps_hz': rate_hz or 'not measured',
              'threshold': config.threshold,
              'input_units': input_units, 'sensor_profile': sensor_profile}
    values.update(by_map)  # identified_axes, issue 10's posterior sd keys
    for key, value in flatten(stats):
        values.setdefault(key, value)
    values.update(state_values)
    return values


#: Still windows the gravity learner must have refused, with none used, before the
#: calibration status WARNs that the input's unit may be wrong (m/s^2 read as g: every
#: still window 9.8 g long; g read as m/s^2: 0.1 g).
UNIT_SUSPECT_WINDOWS = 10


def unusable_still_windows(stats):
    """Return ``(rejected for their norm, for their motion)`` of unusable still windows.

    None unless no still window was usable and at least :data:`UNIT_SUSPECT_WINDOWS`,
    half the still ones, were refused for either (``stats``: the pipeline's, with its
    ``gravity_quality``).

    >>> unusable_still_windows({'gravity_quality': {'passive': 12, 'used': 0,
    ...                                             'rejected_norm': 12}})
    (12, 0)
    >>> unusable_still_windows({'gravity_quality': {'passive': 12, 'used': 1,
    ...                                             'rejected_norm': 11}}) is None
    True
    """
    quality = stats.get('gravity_quality') or {}
    norm, motion = quality.get('rejected_norm', 0), quality.get('rejected_motion', 0)
    refused = norm + motion
    if quality.get('used', 0) or refused < UNIT_SUSPECT_WINDOWS \
            or 2 * refused < quality.get('passive', 0):
        return None
    return norm, motion


def calibration_level(config, stats, cal, prior_source, save_error=None):
    """Return ``(level, message)`` of the ``calibration`` status.

    Warm-up is a normal phase, not a fault: OK, and the message says how far it is;
    WARN when no still window could be used (:func:`unusable_still_windows`: the input's
    unit is likely wrong). A failing save (``save_error``, its reason) raises the level
    to WARN.
    """
    if stats.get('warmup_done', False):
        level, message = OK, f'{cal.method} calibration in force'
    else:
        learned = (stats.get('windows_learned') or {}).get(config.method)
        need = (config.gravity_warmup_windows if config.method == 'gravity'
                else config.warmup_windows)
        learned = learned if learned is not None else 0
        level, message = OK, (
            f'warm-up: publishing the prior ({prior_source}); {learned} of {need} windows '
            'learned' if need else
            f'warm-up: publishing the prior ({prior_source}) until the first still window')
        refused = unusable_still_windows(stats)
        if refused is not None:
            level = WARN
            message += (f'; no still window usable ({refused[0]} far from 1 g under the '
                        f'prior, {refused[1]} moving too much): is input_units right?')
    if save_error is not None:
        level, message = max(level, WARN), f'{message}; saves fail: {save_error}'
    return level, message


def input_level(rate_hz, expected_hz, dropped=0, lost=0):
    """Return ``(level, message)`` of the ``input`` status for this period.

    The rate checked as diagnostic_updater's FrequencyStatus does; an OK period in which
    ``dropped`` samples were dropped, or about ``lost`` were lost upstream (stamps), is
    a WARN that says so (the first reason found).
    """
    level, message = frequency_level(rate_hz, expected_hz)
    if dropped > 0 and level == OK:
        level, message = WARN, f'{message}; {dropped} samples dropped'
    if lost > 0 and level == OK:
        level, message = WARN, f'{message}; about {lost} samples lost upstream (stamps)'
    return level, message


def input_values(rate_hz, expected_hz, counters):
    """Return the ``input`` status's values, in order.

    The rate of this period, the expected rate, then the counters
    (InputCounters.as_dict: received, published, each drop and event kind, lost_estimate).
    """
    values = {'rate_hz': rate_hz, 'expected_rate_hz': expected_hz}
    values.update(counters)
    return values


def warns_no_input(level, received):
    """Return whether the ``input`` status at ``level`` is worth a log line.

    It is when an ERROR (no input this period) comes after samples had arrived; a node
    that never had any says so in diagnostics only.
    """
    return level == ERROR and received > 0


class PeriodMarks:
    """What the counters were at the previous diagnostics period: the rates over one.

    >>> marks = PeriodMarks(now=0.0)
    >>> marks.advance(2.0, received=40, dropped=1, lost=0)
    (20.0, 1, 0)
    >>> marks.advance(3.0, received=40, dropped=1, lost=3)
    (0.0, 0, 3)
    """

    def __init__(self, now):
        self.time = now
        self.received = 0
        self.dropped = 0
        self.lost = 0

    def advance(self, now, received, dropped, lost):
        """Return ``(rate Hz, new drops, new losses)`` since the last call; move the marks."""
        rate = (received - self.received) / max(now - self.time, 1e-9)
        new = (rate, dropped - self.dropped, lost - self.lost)
        self.time, self.received, self.dropped, self.lost = now, received, dropped, lost
        return new
