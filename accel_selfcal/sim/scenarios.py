"""Scenarios of the simulated torso-worn ZSTAR: schedules, temperatures, the Recording.

``simulate(scenario, seed)``: the seed picks the sensor (random stream ``[seed, 0]``),
the scenario picks what the wearer does (stream ``[seed, crc32(scenario)]``) and the noise
(``[seed, crc32(scenario), 1]``), so the same seed in two scenarios is the same sensor.
"""
import dataclasses
import math
import zlib

import numpy as np

from accel_selfcal.core.types import Recording
from accel_selfcal.sim import body
from accel_selfcal.sim.sensor import draw_generic_sensor, draw_sensor, measure, SensorParams

#: The scenarios :func:`simulate` knows.
SCENARIOS = ('showcase', 'rotational', 'drift', 'freeliving', 'shortwaist')

#: The paper's Table I: (begin s, end s, label); 'go' is labelled 'walk'.
SHOWCASE_TABLE = (
    (0, 200, 'stand'), (200, 500, 'sit'), (500, 600, 'walk'), (600, 1200, 'sit'),
    (1200, 1400, 'stand'), (1400, 2050, 'sit'), (2050, 2250, 'walk'), (2250, 2450, 'sit'),
    (2450, 2950, 'lie:supine'),
)

#: The scripted waist protocol of ``shortwaist``: (label, nominal seconds); each length
#: varies by U(0.85, 1.15). Stand, walk, sit, stairs and lying supine only, so the
#: medio-lateral axis y stays near horizontal throughout (as on a real waist-worn
#: protocol); 11 to 14 minutes.
SHORTWAIST_PROTOCOL = (
    ('stand', 50), ('walk', 80), ('sit', 100), ('stand', 30), ('stairs', 50),
    ('walk', 50), ('lie:supine', 100), ('sit', 80), ('stand', 30), ('stairs', 40),
    ('walk', 50), ('sit', 50),
)

#: The order of the six poses of the rotational measurement.
POSES = ('x_up', 'x_down', 'y_up', 'y_down', 'z_up', 'z_down')

#: Default length of the scenarios without a natural one, in seconds.
DEFAULT_DURATION_S = {'drift': 4 * 3600.0, 'freeliving': 6 * 3600.0}

#: Spacing of the temperature knots kept in ``Recording.meta`` (linear in between).
TEMPERATURE_STEP_S = 10.0

AXES = ('x vertical (reads +1 g upright), y medio-lateral (to the right), '
        'z antero-posterior (forward)')

_MAX_SAMPLES = 200_000_000


#: The sensors :func:`simulate` can emit: the ZSTAR (8-bit counts) or a generic consumer
#: MEMS accelerometer already in m/s^2 (``generic_mems`` profile).
SENSORS = ('zstar', 'generic_si')


def simulate(scenario, seed=0, duration=None, rate_hz=20.0, sensor='zstar', cross_axis=1.0,
             table_faces=False):
    """Return a simulated recording of ``scenario`` by the sensor that ``seed`` picks.

    Parameters
    ----------
    scenario : str
        ``showcase`` (the paper's Table I, 2950 s), ``rotational`` (six poses of about
        100 s with turns between, about 625 s), ``drift`` (the sensor lying still on a
        table mostly, worn now and then, under a temperature cycle; default 4 h) or
        ``freeliving`` (random daily activity including lying on all sides; default 6 h)
        or ``shortwaist`` (:data:`SHORTWAIST_PROTOCOL`, 11-14 min: a waist sensor
        whose y axis stays near horizontal throughout).
    seed : int
        Non-negative; picks the sensor (and, with the scenario, the wearer's doings).
    duration : float, optional
        Seconds. Truncates ``showcase`` and ``rotational`` (they cannot be longer than
        their natural length); sets the length of ``drift`` and ``freeliving``.
    rate_hz : float
        Sample rate (the ZSTAR streams at 20 Hz; an IMU driver typically 100-1000 Hz).
    sensor : {'zstar', 'generic_si'}
        ``zstar``: 8-bit counts (:func:`~accel_selfcal.sim.sensor.draw_sensor`);
        ``generic_si``: float m/s^2 of a consumer MEMS part
        (:func:`~accel_selfcal.sim.sensor.draw_generic_sensor`), ``meta['input_units']``
        ``m/s^2``, ``factory`` the driver's nominal scaling.
        A :class:`~accel_selfcal.sim.sensor.SensorParams` is used as the (ZSTAR) sensor
        instead of the one ``seed`` picks (the seed still picks the wearer and the noise):
        e.g. a sensor drawn from a calibration prior.
    cross_axis : float
        Scales the sensor's cross-axis terms (the off-diagonal of its matrix): 1 as drawn,
        0 a sensor without them, 2 the spread doubled. Finite and >= 0.
    table_faces : bool
        ``drift`` only: each rest on the table is split in three and the sensor laid on
        its six faces in turn (:data:`POSES`, cycling over the recording), so that every
        axis is seen at +1 g and -1 g at several temperatures (the sphere van Hees et al.
        2014 and GGIR ask of a recording before they calibrate it). False: z up on every
        rest (the recording as before).

    Returns
    -------
    Recording
        ``t_ns`` = k * (1e9 / rate_hz) from 0, ``raw`` uint8 counts, ``truth_g`` (g, in
        the sensor's axes), ``labels``, ``factory`` (the ``K`` answer),
        ``true_calibration`` (method ``truth``, at 25 degC, per axis) and ``meta``
        (JSON-ready: scenario, seed, sensor parameters, temperature knots, schedule).

    Raises
    ------
    ValueError
        Unknown scenario, negative or non-integer seed, non-positive or too long
        duration, rate outside (0, 1000] Hz.

    Examples
    --------
    >>> rec = simulate('showcase', seed=1)
    >>> len(rec), rec.raw.dtype.name, str(rec.labels[0])
    (59000, 'uint8', 'stand')
    """
    if scenario not in SCENARIOS:
        raise ValueError(f'scenario must be one of {", ".join(SCENARIOS)}, not {scenario!r}')
    if table_faces and scenario != 'drift':
        raise ValueError(f'table_faces is a drift scenario option, not {scenario!r}\'s')
    rate = _check_rate(rate_hz)
    if isinstance(sensor, SensorParams):
        params, sensor = sensor, 'zstar'
    elif sensor not in SENSORS:
        raise ValueError(f'sensor must be one of {", ".join(SENSORS)} or a SensorParams, '
                         f'not {sensor!r}')
    else:
        params = draw_sensor(seed) if sensor == 'zstar' else draw_generic_sensor(seed)
    params = scaled_cross_axis(params, cross_axis)
    code = zlib.crc32(scenario.encode())
    wearer = np.random.default_rng([int(seed), code])
    noise_rng = np.random.default_rng([int(seed), code, 1])
    natural = None
    if scenario == 'showcase':
        natural = float(SHOWCASE_TABLE[-1][1])
    if scenario == 'shortwaist':
        natural = float(sum(length for _, length in SHORTWAIST_PROTOCOL)) * 1.15 + 60.0
    if duration is None and scenario != 'shortwaist':
        duration = DEFAULT_DURATION_S.get(scenario, natural)
    duration = _check_duration(duration, natural, scenario)
    if scenario == 'rotational':
        plan = _rotational_plan(wearer)
        natural = sum(seg[1] for seg in plan)
        if duration is None or duration > natural + 1e-9:
            if duration is not None:
                raise ValueError(f'rotational lasts {natural:.1f} s; duration {duration} s '
                                 'is longer')
            duration = natural
        mounting = None
    else:
        plan = {'showcase': _showcase_plan, 'drift': _drift_plan,
                'freeliving': _freeliving_plan,
                'shortwaist': _shortwaist_plan}[scenario](wearer, duration)
        if table_faces:
            plan = _on_faces(plan)
        if scenario == 'shortwaist' and duration is None:
            duration = sum(seg[1] for seg in plan)
        mounting = params.mounting
    n = int(round(duration * rate))
    if n < 1:
        raise ValueError(f'duration {duration} s holds no sample at {rate} Hz')
    if n > _MAX_SAMPLES:
        raise ValueError(f'{n} samples is more than the simulator makes ({_MAX_SAMPLES})')
    segments, schedule = _to_samples(plan, rate, n)
    truth, labels = body.render(segments, rate, wearer, mounting)
    knots = _temperature_knots(scenario, wearer, duration)
    temp = _interp_temperature(knots, TEMPERATURE_STEP_S, n, rate)
    raw = measure(params, truth, temp, noise_rng)
    meta = {
        'scenario': scenario, 'seed': int(seed), 'rate_hz': rate, 'duration_s': n / rate,
        'axes': AXES, 't0_ns': 0, 'sensor': params.to_dict(),
        'temperature_step_s': TEMPERATURE_STEP_S,
        'temperature_knots_c': [round(float(v), 4) for v in knots],
        'schedule': schedule, 'mounted': mounting is not None,
        'sensor_kind': sensor, 'input_units': 'counts' if sensor == 'zstar' else 'm/s^2',
    }
    if table_faces:
        meta['table_faces'] = True
    return Recording(t_ns=_stamps(n, rate), raw=raw, truth_g=truth, labels=labels,
                     factory=params.factory_calibration(),
                     true_calibration=params.true_calibration(), rate_hz=rate, meta=meta)


def scaled_cross_axis(params, factor):
    """Return ``params`` with its cross-axis terms times ``factor`` (the same if 1)."""
    factor = float(factor)
    if not (math.isfinite(factor) and factor >= 0):
        raise ValueError(f'cross_axis must be finite and >= 0, got {factor!r}')
    if factor == 1.0:
        return params
    eye = np.eye(3)
    return dataclasses.replace(params, cross_axis=eye + factor * (params.cross_axis - eye))


def temperature_c(recording):
    """Return the sensor temperature (degC) at each sample of a simulated recording."""
    meta = _sim_meta(recording)
    knots = np.asarray(meta['temperature_knots_c'], dtype=float)
    step = float(meta.get('temperature_step_s', TEMPERATURE_STEP_S))
    t_s = (np.asarray(recording.t_ns, dtype=np.int64) - int(meta.get('t0_ns', 0))) * 1e-9
    return np.interp(t_s, np.arange(knots.size) * step, knots)


def sensor_params(recording):
    """Return the :class:`SensorParams` of a simulated recording (from its meta)."""
    return SensorParams.from_dict(_sim_meta(recording)['sensor'])


def oracle_g(recording, cross_axis=False):
    """Return the counts calibrated with the sensor's true map at each sample's temperature.

    This is the floor for a per-axis calibration against ``truth_g``: what is left is
    quantisation (1 count is about 43 mg), noise and (unless ``cross_axis``) the
    cross-axis terms. With ``cross_axis=True`` the cross-axis matrix is inverted too.

    Parameters
    ----------
    recording : Recording
        Made by :func:`simulate` (its ``meta`` holds the sensor and the temperature).
    cross_axis : bool
        Also undo the cross-axis terms.

    Returns
    -------
    ndarray (N, 3)
        In g, in the sensor's axes.

    Raises
    ------
    ValueError
        When the recording carries no simulator meta.
    """
    params = sensor_params(recording)
    temp = temperature_c(recording)
    raw = np.asarray(recording.raw, dtype=float)
    g = (raw - params.offset_at(temp)) / params.sensitivity_at(temp)
    if cross_axis:
        g = body.transform(g, np.linalg.inv(params.cross_axis))
    return g


# -- plans: lists of (label, seconds, kind, options) ------------------------------------

def _showcase_plan(rng, duration):
    cadence = rng.uniform(1.65, 2.05)
    plan = []
    for i, (begin, end, label) in enumerate(SHOWCASE_TABLE):
        length = float(end - begin)
        if i > 0:
            move = rng.uniform(2.0, 4.0)
            plan.append(('transition', move, 'transition', {}))
            length -= move
        plan.append(_activity(rng, label, length, cadence))
    return plan


def _shortwaist_plan(rng, duration):
    cadence = rng.uniform(1.65, 2.05)
    plan = []
    for i, (label, seconds) in enumerate(SHORTWAIST_PROTOCOL):
        if i > 0:
            plan.append(_move(rng, plan, (label,)))
        length = float(seconds) * rng.uniform(0.85, 1.15)
        if label == 'stairs':
            # stairs: a slower, more vigorous gait without turns (the body model's walk)
            plan.append(('stairs', length, 'walk',
                         {'cadence_hz': float(np.clip(cadence * 0.85, 1.2, 2.1)),
                          'turns': False}))
        else:
            plan.append(_activity(rng, label, length, cadence))
    return plan


def _rotational_plan(rng):
    plan = []
    for i, name in enumerate(POSES):
        if i > 0:
            plan.append(('turn', rng.uniform(3.0, 6.0), 'transition',
                         {'vigour_g': (0.05, 0.2)}))
        plan.append((name, rng.uniform(95.0, 105.0), 'pose',
                     {'pose': name, 'tilt_deg': rng.uniform(1.0, 3.0)}))
    return plan


def _drift_plan(rng, duration):
    cadence = rng.uniform(1.65, 2.05)
    plan, t = [], 0.0
    while t < duration:
        rest = rng.uniform(900.0, 1800.0)
        plan.append(('lie:table', rest, 'pose',
                     {'pose': 'z_up', 'tilt_deg': rng.uniform(0.0, 2.0), 'unmounted': True}))
        t += rest
        if t >= duration:
            break
        worn = [('transition', rng.uniform(2.0, 4.0), 'transition', {}),
                _activity(rng, 'stand', rng.uniform(60.0, 120.0), cadence),
                ('transition', rng.uniform(1.0, 2.0), 'transition', {'vigour_g': (0.05, 0.1)}),
                _activity(rng, 'walk', rng.uniform(120.0, 300.0), cadence),
                ('transition', rng.uniform(2.0, 4.0), 'transition', {}),
                _activity(rng, 'sit', rng.uniform(120.0, 300.0), cadence),
                ('transition', rng.uniform(2.0, 4.0), 'transition', {})]
        plan += worn
        t += sum(seg[1] for seg in worn)
    return plan


#: Seconds of the turn between two faces of a table rest (``table_faces``).
FACE_TURN_S = 2.0


def _on_faces(plan):
    """Return the drift plan with each table rest split in three, on the faces in turn.

    No draw from the wearer's generator: the schedule's lengths and the rest of the plan
    stay as drawn (the three parts and their two turns last what the rest lasted).
    """
    out, face = [], 0
    for label, seconds, kind, options in plan:
        if label != 'lie:table':
            out.append((label, seconds, kind, options))
            continue
        part = (seconds - 2 * FACE_TURN_S) / 3.0
        for k in range(3):
            if k:
                out.append(('transition', FACE_TURN_S, 'transition', {}))
            out.append((label, part, kind, dict(options, pose=POSES[face % len(POSES)])))
            face += 1
    return out


_NEXT = {
    'sit': (('stand', 0.55), ('walk', 0.30), ('lie', 0.15)),
    'stand': (('walk', 0.50), ('sit', 0.40), ('lie', 0.10)),
    'walk': (('stand', 0.50), ('sit', 0.50)),
    'lie': (('sit', 0.60), ('stand', 0.40)),
}
_LENGTH_S = {'sit': (180.0, 2400.0), 'stand': (30.0, 480.0), 'walk': (30.0, 600.0),
             'lie': (300.0, 1800.0)}


def _freeliving_plan(rng, duration):
    cadence = rng.uniform(1.65, 2.05)
    plan, t = [], 0.0
    state = str(rng.choice(('sit', 'stand', 'walk')))
    nap_at = 0.35 * duration
    napped = False
    sides = list(rng.permutation(body.LIE_SIDES))
    while t < duration:
        if not napped and t >= nap_at:
            # a rest that visits all four lying postures
            each = min(rng.uniform(240.0, 720.0), max(0.05 * duration, 20.0))
            nap = [_lie_side(rng, side, each * rng.uniform(0.8, 1.2)) for side in
                   rng.permutation(body.LIE_SIDES)]
            for seg in nap:
                plan.append(_move(rng, plan, seg))
                plan.append(seg)
            t += sum(seg[1] for seg in plan[-2 * len(nap):])
            napped = True
            state = 'lie'
            continue
        state = _draw_next(rng, state)
        lo, hi = _LENGTH_S[state]
        length = rng.uniform(lo, hi)
        if state == 'lie':
            segs = []
            count = int(rng.integers(1, 3))
            for _ in range(count):
                if not sides:
                    sides = list(rng.permutation(body.LIE_SIDES))
                segs.append(_lie_side(rng, sides.pop(), length / count))
        else:
            segs = [_activity(rng, state, length, cadence)]
        for seg in segs:
            move = _move(rng, plan, seg)
            plan += [move, seg]
            t += move[1] + seg[1]
    return plan


def _draw_next(rng, state):
    names, probs = zip(*_NEXT[state])
    return str(rng.choice(names, p=probs))


def _move(rng, plan, seg):
    """Return the transition before ``seg`` (short and mild between stand and walk)."""
    prev = plan[-1][0] if plan else None
    if prev is None:
        return ('transition', 0.0, 'transition', {})
    kinds = {prev.split(':')[0], seg[0].split(':')[0]}
    if kinds <= {'stand', 'walk'}:
        return ('transition', rng.uniform(1.0, 2.0), 'transition', {'vigour_g': (0.05, 0.1)})
    return ('transition', rng.uniform(2.0, 5.0), 'transition', {})


def _lie_side(rng, side, length):
    return (f'lie:{side}', length, 'lie', {'side': str(side)})


def _activity(rng, label, length, cadence):
    if label == 'walk':
        bout = float(np.clip(cadence + rng.uniform(-0.05, 0.05), 1.6, 2.1))
        return ('walk', length, 'walk', {'cadence_hz': bout})
    if label.startswith('lie'):
        side = label.split(':', 1)[1] if ':' in label else 'supine'
        return _lie_side(rng, side, length)
    return (label, length, label, {})


def _to_samples(plan, rate, n):
    """Return (segments in samples, JSON schedule) cut to ``n`` samples, exact boundaries."""
    segments, schedule = [], []
    t = 0.0
    start = 0
    for label, seconds, kind, options in plan:
        t += seconds
        stop = min(int(round(t * rate)), n)
        if stop > start:
            segments.append((label, stop - start, kind, options))
            schedule.append([start / rate, stop / rate, label])
        start = max(start, stop)
        if start >= n:
            break
    if start < n and segments:
        label, length, kind, options = segments[-1]
        segments[-1] = (label, length + n - start, kind, options)
        schedule[-1][1] = n / rate
    return segments, schedule


# -- temperature --------------------------------------------------------------------

def _temperature_knots(scenario, rng, duration):
    """Return the temperature (degC) every TEMPERATURE_STEP_S seconds, covering duration."""
    count = int(math.ceil(duration / TEMPERATURE_STEP_S)) + 2
    t = np.arange(count) * TEMPERATURE_STEP_S
    wander = body.smooth_noise(rng, count, 1.0 / TEMPERATURE_STEP_S, 1.0 / 1800.0, 0.0, 0.2)
    if scenario == 'showcase':
        base = 31.0 - 4.0 * np.exp(-t / 900.0)       # warming up on the body
    elif scenario == 'rotational':
        base = np.full(count, 23.0)                  # a lab table
    elif scenario == 'shortwaist':
        base = 30.0 - 3.0 * np.exp(-t / 600.0)       # a lab, the sensor warming on the body
    elif scenario == 'drift':
        peak = rng.uniform(14.0, 20.0)               # a sunny day: figure VI
        base = 21.0 + peak * np.sin(np.pi * np.clip(t / max(duration, 1.0), 0.0, 1.0)) ** 2
    else:
        base = 30.0 + 1.5 * np.sin(2.0 * np.pi * t / (6 * 3600.0))
    return base + wander


def _interp_temperature(knots, step, n, rate):
    t_s = np.arange(n) / rate
    return np.interp(t_s, np.arange(knots.size) * step, knots)


# -- checks ---------------------------------------------------------------------------

def _check_rate(rate_hz):
    try:
        rate = float(rate_hz)
    except (TypeError, ValueError):
        raise ValueError(f'rate_hz must be a number, not {rate_hz!r}') from None
    if not (math.isfinite(rate) and 0.0 < rate <= 1000.0):
        raise ValueError(f'rate_hz must be in (0, 1000], got {rate_hz!r}')
    return rate


def _check_duration(duration, natural, scenario):
    if duration is None:
        return None
    try:
        value = float(duration)
    except (TypeError, ValueError):
        raise ValueError(f'duration must be a number of seconds, not {duration!r}') from None
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'duration must be positive and finite, got {duration!r}')
    if natural is not None and value > natural + 1e-9:
        raise ValueError(f'{scenario} lasts {natural:g} s; duration {value:g} s is longer')
    return value


def _stamps(n, rate):
    period = 1e9 / rate
    if abs(period - round(period)) < 1e-6:
        return np.arange(n, dtype=np.int64) * np.int64(round(period))
    return np.round(np.arange(n) * period).astype(np.int64)


def _sim_meta(recording):
    meta = getattr(recording, 'meta', None) or {}
    if 'sensor' not in meta or 'temperature_knots_c' not in meta:
        raise ValueError('not a simulated recording (no sensor parameters in meta)')
    return meta
