"""What the wearer does: true acceleration of a torso-worn sensor, in g (pure numpy).

Axis convention (the body frame, and the sensor's own axes up to the mounting rotation):
``x`` vertical (cranial, reads about +1 g upright), ``y`` medio-lateral (to the wearer's
right), ``z`` antero-posterior (forward, out of the chest/belly). The frame is right-handed.
An accelerometer at rest reads the world's *up* direction in its own axes (specific force),
so: upright ``(1, 0, 0)``, supine ``(0, 0, 1)``, prone ``(0, 0, -1)``, lying on the left
side (right side up) ``(0, 1, 0)``, on the right side ``(0, -1, 0)``.

Every generator returns ``(grav, dyn)``: the unit *up* vector per sample (the gravity part,
1 g) and the motion part in g, both ``(n, 3)`` in body axes. :func:`render` joins segments,
fills the transitions between them and applies the mounting rotation. See
docs/simulator.md for the model, its parameters and the check against real gait data.
"""
import numpy as np

#: Stride-harmonic amplitudes (g) of the trunk's dynamic acceleration while walking, for
#: harmonics k = 1..10 of the stride frequency (half the step frequency), per axis
#: (x vertical, y medio-lateral, z antero-posterior), at a cadence of 1.75 steps/s.
#: Shaped after the mobgap lower-back recordings (``bench/sim_realism.py``): even
#: harmonics dominate vertically and antero-posteriorly, odd ones medio-laterally.
WALK_HARMONICS = np.array([
    # x      y      z
    [0.020, 0.088, 0.039],   # k = 1 (stride frequency)
    [0.096, 0.028, 0.075],   # k = 2 (step frequency)
    [0.018, 0.033, 0.018],
    [0.045, 0.015, 0.029],
    [0.018, 0.030, 0.013],
    [0.044, 0.012, 0.022],
    [0.016, 0.025, 0.009],
    [0.030, 0.010, 0.013],
    [0.013, 0.020, 0.007],
    [0.018, 0.008, 0.009],
])

#: Cadence (steps per second) at which :data:`WALK_HARMONICS` hold.
WALK_REFERENCE_CADENCE = 1.75

#: Broadband (non-harmonic) part of walking, rms in g per axis, from 0.7 Hz up to
#: :data:`WALK_BROADBAND_TOP_HZ` (and below 0.45 of the sample rate).
WALK_BROADBAND_RMS = np.array([0.085, 0.075, 0.075])

#: Upper edge (Hz) of the broadband part per axis (antero-posterior is the smoothest).
WALK_BROADBAND_TOP_HZ = (15.0, 15.0, 6.0)

#: Slow (0.1-0.7 Hz) trunk motion while walking (speed changes, looking around, turning),
#: rms in g per axis.
WALK_SLOW_RMS = np.array([0.065, 0.070, 0.075])

#: Labels of the four lying postures (``lie:<side>``).
LIE_SIDES = ('supine', 'prone', 'left', 'right')

_RNG_TYPES = (np.random.Generator,)


def up_vector(pitch_deg, roll_deg):
    """Return the unit up vector in body axes for a trunk pitch and roll (degrees).

    Parameters
    ----------
    pitch_deg : array_like
        Rotation about the medio-lateral axis; positive reclines backward (``z`` turns up),
        +90 is supine, -90 prone.
    roll_deg : array_like
        Rotation about the antero-posterior axis; positive leans onto the left side
        (``y``, the right side, turns up), +90 is lying on the left side.

    Returns
    -------
    ndarray, shape (..., 3)
        ``(cos p cos r, sin r, sin p cos r)``.
    """
    p = np.radians(np.asarray(pitch_deg, dtype=float))
    r = np.radians(np.asarray(roll_deg, dtype=float))
    p, r = np.broadcast_arrays(p, r)
    cr = np.cos(r)
    return np.stack([np.cos(p) * cr, np.sin(r), np.sin(p) * cr], axis=-1)


def transform(vectors, matrix):
    """Return ``vectors @ matrix.T`` for (n, 3) vectors (elementwise: no BLAS threads)."""
    m = np.asarray(matrix, dtype=float)
    v = np.asarray(vectors, dtype=float)
    out = np.empty(v.shape)
    for i in range(3):
        out[:, i] = v[:, 0] * m[i, 0] + v[:, 1] * m[i, 1] + v[:, 2] * m[i, 2]
    return out


def rotation_matrix(axis, angle_deg):
    """Return the 3x3 rotation by ``angle_deg`` about ``axis`` (Rodrigues)."""
    axis = np.asarray(axis, dtype=float)
    norm = np.linalg.norm(axis)
    if not np.isfinite(norm) or norm == 0.0:
        raise ValueError('rotation axis must be a non-zero finite vector')
    k = axis / norm
    a = np.radians(float(angle_deg))
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(a) * kx + (1.0 - np.cos(a)) * (kx @ kx)


def random_rotation(rng, min_deg, max_deg):
    """Return a rotation of a random angle in [min_deg, max_deg] about a random axis."""
    axis = rng.normal(size=3)
    while np.linalg.norm(axis) < 1e-6:
        axis = rng.normal(size=3)
    return rotation_matrix(axis, rng.uniform(min_deg, max_deg))


def smooth_noise(rng, n, rate_hz, f_hi, f_lo=0.0, rms=1.0):
    """Return ``n`` samples of band-limited Gaussian noise with the given rms.

    White noise shaped in the frequency domain (a raised-cosine roll-off around ``f_lo``
    and ``f_hi``), scaled so that the process has the given rms (one stretch of it
    varies around that); a slow band is made on a coarser grid and interpolated.
    ``rms`` may be a sequence (one column each: shape (n, len(rms))). Zeros when the
    band holds nothing.
    """
    rms_arr = np.atleast_1d(np.asarray(rms, dtype=float))
    cols = rms_arr.size
    shape = (max(n, 0), cols) if np.ndim(rms) else (max(n, 0),)
    if n <= 1 or not np.any(rms_arr):
        return np.zeros(shape)
    step = int(rate_hz / (5.0 * f_hi)) if f_hi > 0 else 1
    step = max(1, min(step, n // 16))
    m = -(-n // step) + 1
    size = _fast_size(m)
    spec = np.fft.rfft(rng.standard_normal((size, cols)), axis=0)
    f = np.fft.rfftfreq(size, step / rate_hz)
    gain = np.ones_like(f)
    if f_hi < f[-1]:
        gain *= _soft_step((f_hi * 1.25 - f) / (f_hi * 0.5 + 1e-12))
    if f_lo > 0.0:
        gain *= _soft_step((f - f_lo * 0.75) / (f_lo * 0.5))
    gain[0] = 0.0
    out = np.fft.irfft(spec * gain[:, None], size, axis=0)[:m]
    if step > 1:
        grid = np.arange(m) * step
        fine = np.arange(n)
        out = np.stack([np.interp(fine, grid, out[:, c]) for c in range(cols)], axis=1)
    else:
        out = out[:n]
    # scale by the process's rms (not the sample's): a short stretch of a slow
    # process varies little, as it should
    power = gain ** 2
    full = power[0] + 2.0 * power[1:].sum() - (power[-1] if size % 2 == 0 else 0.0)
    if not full > 1e-12:
        return np.zeros(shape)
    out = out * (rms_arr / np.sqrt(full / size))
    return out if np.ndim(rms) else out[:, 0]


def _fast_size(n):
    """Return the smallest 2^a 3^b 5^c at least ``n`` (a fast FFT length)."""
    best = 1 << max(0, int(n - 1).bit_length())
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            size = p35
            while size < n:
                size *= 2
            best = min(best, size)
            p35 *= 3
        p5 *= 5
    return best


def _soft_step(x):
    """Raised-cosine step: 0 for x <= 0, 1 for x >= 1."""
    x = np.clip(x, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def _bursts(rng, n, rate_hz, rate_per_s, dur_s, rms_g, band_hz):
    """Return (n, 3) short bursts of motion (fidgets) at Poisson times, Hann-windowed."""
    out = np.zeros((n, 3))
    count = rng.poisson(rate_per_s * n / rate_hz)
    for _ in range(count):
        m = max(int(rng.uniform(*dur_s) * rate_hz), 3)
        if m >= n:
            continue
        start = int(rng.integers(0, n - m))
        amp = rng.uniform(*rms_g)
        burst = smooth_noise(rng, m, rate_hz, band_hz[1], band_hz[0], np.full(3, amp))
        out[start:start + m] += burst * np.hanning(m)[:, None] * np.sqrt(2.0)
    return out


def _still_dyn(rng, n, rate_hz, rms_g, f_hi):
    """Return (n, 3) small continuous motion (sway, breathing) of the given rms per axis."""
    return smooth_noise(rng, n, rate_hz, f_hi, 0.05, rms_g)


def stand(rng, n, rate_hz):
    """Return ``(grav, dyn)`` for quiet standing: a slight lean and postural sway.

    Lean: pitch U(-4, 3) deg, roll U(-2, 2) deg; sway: 0.7 deg rms below 1 Hz; motion
    5 mg rms per axis below 2 Hz.
    """
    pitch = rng.uniform(-4.0, 3.0) + smooth_noise(rng, n, rate_hz, 1.0, 0.03, 0.7)
    roll = rng.uniform(-2.0, 2.0) + smooth_noise(rng, n, rate_hz, 1.0, 0.03, 0.5)
    return up_vector(pitch, roll), _still_dyn(rng, n, rate_hz, (0.005, 0.005, 0.005), 2.0)


def sit(rng, n, rate_hz):
    """Return ``(grav, dyn)`` for sitting: reclined by a slowly varying angle, fidgets.

    Recline: pitch U(5, 25) deg drifting by 3 deg rms (below 0.01 Hz), roll U(-3, 3) deg;
    motion 3 mg rms; fidgets about once a minute, 1-3 s of 30-100 mg rms at 0.5-4 Hz.
    """
    pitch = rng.uniform(5.0, 25.0) + smooth_noise(rng, n, rate_hz, 0.01, 0.0, 3.0)
    roll = rng.uniform(-3.0, 3.0) + smooth_noise(rng, n, rate_hz, 0.01, 0.0, 1.0)
    dyn = _still_dyn(rng, n, rate_hz, (0.003, 0.003, 0.003), 2.0)
    dyn += _bursts(rng, n, rate_hz, 1.0 / 60.0, (1.0, 3.0), (0.03, 0.10), (0.5, 4.0))
    return up_vector(pitch, roll), dyn


def lie(rng, n, rate_hz, side='supine'):
    """Return ``(grav, dyn)`` for lying on ``side`` (supine, prone, left, right).

    Supine: pitch 90 - U(0, 20) deg (a pillow raises the trunk), roll U(-10, 10);
    prone: pitch -(90 - U(0, 10)); left/right: roll +-(90 - U(0, 15)), pitch U(-10, 10).
    Motion: breathing and small shifts, 2 mg rms, and rare small movements.
    """
    if side == 'supine':
        pitch, roll = 90.0 - rng.uniform(0.0, 20.0), rng.uniform(-10.0, 10.0)
    elif side == 'prone':
        pitch, roll = -(90.0 - rng.uniform(0.0, 10.0)), rng.uniform(-10.0, 10.0)
    elif side == 'left':
        pitch, roll = rng.uniform(-10.0, 10.0), 90.0 - rng.uniform(0.0, 15.0)
    elif side == 'right':
        pitch, roll = rng.uniform(-10.0, 10.0), -(90.0 - rng.uniform(0.0, 15.0))
    else:
        raise ValueError(f'side must be one of {LIE_SIDES}, not {side!r}')
    pitch = pitch + smooth_noise(rng, n, rate_hz, 0.005, 0.0, 1.0)
    roll = roll + smooth_noise(rng, n, rate_hz, 0.005, 0.0, 1.0)
    dyn = _still_dyn(rng, n, rate_hz, (0.002, 0.002, 0.002), 1.0)
    dyn += _bursts(rng, n, rate_hz, 1.0 / 600.0, (1.0, 3.0), (0.02, 0.06), (0.5, 3.0))
    return up_vector(pitch, roll), dyn


def walk(rng, n, rate_hz, cadence_hz=None, turns=True):
    """Return ``(grav, dyn)`` for walking at ``cadence_hz`` steps per second.

    The motion is a sum of stride harmonics (:data:`WALK_HARMONICS`, scaled by
    ``(cadence / 1.75) ** 1.5`` and a per-bout factor U(0.85, 1.15)) with per-bout phases,
    cadence wandering by 2 % rms, amplitudes by 10 %, the phase of harmonic k by
    0.12 + 0.07 k rad (below 1 Hz: stride-to-stride variability), plus a broadband part
    (:data:`WALK_BROADBAND_RMS`, up to :data:`WALK_BROADBAND_TOP_HZ`), a slow part
    (:data:`WALK_SLOW_RMS`), gait initiation and termination ramps of one second, and
    (``turns``) a turn of 1.5-3 s every 8-25 s (a medio-lateral centripetal push of
    0.1-0.25 g). Nothing at or above 0.45 ``rate_hz`` is made (no aliasing).
    Trunk: forward lean U(-8, -2) deg, sway 1 deg rms.
    """
    if cadence_hz is None:
        cadence_hz = rng.uniform(1.6, 2.1)
    cadence_hz = float(cadence_hz)
    if not 0.2 <= cadence_hz <= 4.0:
        raise ValueError(f'cadence_hz must be in [0.2, 4] steps/s, got {cadence_hz}')
    t_rel = smooth_noise(rng, n, rate_hz, 0.1, 0.0, 0.02)
    stride_hz = 0.5 * cadence_hz * (1.0 + t_rel)
    phase = 2.0 * np.pi * np.cumsum(stride_hz) / rate_hz + rng.uniform(0.0, 2.0 * np.pi)
    scale = (cadence_hz / WALK_REFERENCE_CADENCE) ** 1.5 * rng.uniform(0.85, 1.15)
    amp_mod = 1.0 + smooth_noise(rng, n, rate_hz, 0.3, 0.0, 0.10)
    dyn = np.zeros((n, 3))
    nyquist_guard = 0.45 * rate_hz
    for k in range(1, WALK_HARMONICS.shape[0] + 1):
        if k * 0.5 * cadence_hz * 1.06 >= nyquist_guard:
            break
        jitter = smooth_noise(rng, n, rate_hz, 1.0, 0.0, np.full(3, 0.12 + 0.07 * k))
        dyn += WALK_HARMONICS[k - 1] * np.cos(
            (k * phase)[:, None] + rng.uniform(0.0, 2.0 * np.pi, 3) + jitter)
    dyn *= (scale * amp_mod)[:, None]
    for axis in range(3):
        top = min(WALK_BROADBAND_TOP_HZ[axis], nyquist_guard)
        dyn[:, axis] += smooth_noise(rng, n, rate_hz, top, 0.7, WALK_BROADBAND_RMS[axis])
    dyn += smooth_noise(rng, n, rate_hz, 0.7, 0.1, WALK_SLOW_RMS)
    if turns:
        dyn[:, 1] += _turns(rng, n, rate_hz)
    ramp = min(int(rate_hz), n // 2)
    if ramp > 1:
        env = np.ones(n)
        env[:ramp] = _soft_step(np.linspace(0.0, 1.0, ramp))
        env[n - ramp:] = env[:ramp][::-1]
        dyn *= env[:, None]
    pitch = rng.uniform(-8.0, -2.0) + smooth_noise(rng, n, rate_hz, 0.2, 0.0, 1.0)
    roll = rng.uniform(-2.0, 2.0) + smooth_noise(rng, n, rate_hz, 0.2, 0.0, 1.0)
    return up_vector(pitch, roll), dyn


def _turns(rng, n, rate_hz):
    """Return (n,) medio-lateral centripetal acceleration of occasional turns while walking."""
    out = np.zeros(n)
    pos = rng.uniform(8.0, 25.0) * rate_hz
    while pos < n:
        m = max(int(rng.uniform(1.5, 3.0) * rate_hz), 3)
        start = int(pos)
        stop = min(start + m, n)
        push = rng.choice((-1.0, 1.0)) * rng.uniform(0.10, 0.25)
        out[start:stop] += push * np.sin(np.linspace(0.0, np.pi, m))[:stop - start]
        pos += m + rng.uniform(8.0, 25.0) * rate_hz
    return out


def pose(rng, n, rate_hz, axis_sign, tilt_deg):
    """Return ``(grav, dyn)`` for the sensor held still with one axis up or down.

    ``axis_sign`` is e.g. ``'x_up'`` or ``'z_down'``; the surface tilts the pose by
    ``tilt_deg`` in a random direction. Motion: table vibration, 1 mg rms.
    """
    axis, sign = _parse_pose(axis_sign)
    u = np.zeros(3)
    u[axis] = sign
    perp = np.cross(u, rng.normal(size=3))
    perp /= np.linalg.norm(perp)
    rot = rotation_matrix(perp, tilt_deg)
    grav = np.broadcast_to(rot @ u, (n, 3)).copy()
    return grav, _still_dyn(rng, n, rate_hz, (0.001, 0.001, 0.001), 2.0)


def _parse_pose(name):
    try:
        axis_name, direction = name.split('_')
        axis = 'xyz'.index(axis_name)
        sign = {'up': 1.0, 'down': -1.0}[direction]
    except (ValueError, KeyError):
        raise ValueError(f'pose must be x_up, x_down, ..., z_down, not {name!r}') from None
    return axis, sign


def slerp(u0, u1, frac):
    """Return unit vectors from ``u0`` to ``u1`` along the great circle at ``frac`` (n,).

    Nearly opposite vectors turn through a perpendicular waypoint (no singularity).
    """
    u0 = np.asarray(u0, dtype=float) / np.linalg.norm(u0)
    u1 = np.asarray(u1, dtype=float) / np.linalg.norm(u1)
    frac = np.asarray(frac, dtype=float)
    cosang = float(np.clip(u0 @ u1, -1.0, 1.0))
    if cosang < -0.98:
        helper = np.eye(3)[int(np.argmin(np.abs(u0)))]
        mid = np.cross(u0, helper)
        mid /= np.linalg.norm(mid)
        first = frac < 0.5
        out = np.empty(frac.shape + (3,))
        out[first] = slerp(u0, mid, 2.0 * frac[first])
        out[~first] = slerp(mid, u1, 2.0 * frac[~first] - 1.0)
        return out
    ang = np.arccos(cosang)
    if ang < 1e-9:
        return np.broadcast_to(u0, frac.shape + (3,)).copy()
    s = np.sin(ang)
    w0 = np.sin((1.0 - frac) * ang) / s
    w1 = np.sin(frac * ang) / s
    return w0[:, None] * u0 + w1[:, None] * u1


def transition(rng, n, rate_hz, u_from, u_to, vigour_g=(0.1, 0.3)):
    """Return ``(grav, dyn)`` for a posture change from up vector ``u_from`` to ``u_to``.

    The up vector turns along the great circle with a raised-cosine profile; the motion
    is a push of U(vigour_g) g along the trunk plus 0.5-3 Hz movement of a third of it.
    """
    frac = _soft_step(np.linspace(0.0, 1.0, n)) if n > 1 else np.ones(n)
    grav = slerp(u_from, u_to, frac)
    amp = rng.uniform(*vigour_g)
    bump = np.sin(np.pi * np.linspace(0.0, 1.0, n)) if n > 1 else np.zeros(n)
    dyn = np.zeros((n, 3))
    dyn[:, 0] = amp * bump * np.sin(2.0 * np.pi * np.linspace(0.0, 1.0, n))
    dyn += smooth_noise(rng, n, rate_hz, 3.0, 0.5, np.full(3, amp / 3.0)) * bump[:, None]
    return grav, dyn


def render(segments, rate_hz, rng, mounting=None):
    """Render a schedule into true acceleration in the sensor's axes and labels.

    Parameters
    ----------
    segments : list of (label, n_samples, kind, options)
        ``kind`` is ``stand``, ``sit``, ``lie``, ``walk``, ``pose`` or ``transition``;
        ``options`` a dict passed to the generator (``side``, ``cadence_hz``, ``pose``,
        ``tilt_deg``, ``vigour_g``; ``unmounted=True`` when the segment is generated in
        the sensor's own axes, e.g. the device lying on a table). A transition joins the
        segments around it.
    rate_hz : float
        Sample rate.
    rng : numpy.random.Generator
        The wearer's random stream.
    mounting : ndarray (3, 3), optional
        Rotation from body axes to sensor axes (identity when None).

    Returns
    -------
    acc_g : ndarray (N, 3)
        Gravity (1 g along up) plus motion, in the sensor's axes.
    labels : ndarray of object (N,)
    """
    total = int(sum(seg[1] for seg in segments))
    grav = np.zeros((total, 3))
    dyn = np.zeros((total, 3))
    labels = np.empty(total, dtype=object)
    bounds = []
    start = 0
    mount = np.eye(3) if mounting is None else np.asarray(mounting, dtype=float)
    for label, n, kind, options in segments:
        n = int(n)
        bounds.append((start, start + n))
        labels[start:start + n] = label
        if kind != 'transition' and n > 0:
            g, d = _generate(rng, kind, n, rate_hz, options)
            if options.get('unmounted'):
                # given in the sensor's axes (device off the body): undo the mounting
                g, d = transform(g, mount.T), transform(d, mount.T)
            grav[start:start + n] = g
            dyn[start:start + n] = d
        start += n
    for i, (label, n, kind, options) in enumerate(segments):
        if kind != 'transition' or n <= 0:
            continue
        lo, hi = bounds[i]
        u_from = grav[lo - 1] if lo > 0 else _neighbour(grav, bounds, segments, i, +1)
        u_to = grav[hi] if hi < total else u_from
        if not np.any(u_from):
            u_from = u_to if np.any(u_to) else np.array([1.0, 0.0, 0.0])
        if not np.any(u_to):
            u_to = u_from
        g, d = transition(rng, n, rate_hz, u_from, u_to,
                          **{k: v for k, v in options.items() if k == 'vigour_g'})
        grav[lo:hi] = g
        dyn[lo:hi] = d
    acc = grav + dyn
    if mounting is not None:
        acc = transform(acc, mount)
    return acc, labels


def _neighbour(grav, bounds, segments, i, step):
    j = i + step
    while 0 <= j < len(segments):
        lo, hi = bounds[j]
        if segments[j][2] != 'transition' and hi > lo:
            return grav[lo] if step > 0 else grav[hi - 1]
        j += step
    return np.array([1.0, 0.0, 0.0])


def _generate(rng, kind, n, rate_hz, options):
    if kind == 'stand':
        return stand(rng, n, rate_hz)
    if kind == 'sit':
        return sit(rng, n, rate_hz)
    if kind == 'lie':
        return lie(rng, n, rate_hz, options.get('side', 'supine'))
    if kind == 'walk':
        return walk(rng, n, rate_hz, options.get('cadence_hz'), options.get('turns', True))
    if kind == 'pose':
        return pose(rng, n, rate_hz, options['pose'], options.get('tilt_deg', 0.0))
    raise ValueError(f'unknown segment kind {kind!r}')
