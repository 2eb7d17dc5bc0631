"""Units and the ZSTAR / MMA7260Q constants, in one place."""
import math

#: Standard gravity in m/s^2 (used when ``output_units`` is ``m/s^2``).
STANDARD_GRAVITY = 9.80665

#: 8-bit ADC: 3.3 V over 256 counts.
ADC_COUNTS = 256
ADC_VOLTS_PER_COUNT = 3.3 / ADC_COUNTS

#: Nominal 0 g output: half the supply, about count 128.
NOMINAL_ZERO_COUNTS = 128.0

#: MMA7260Q g-select code -> (range in g, sensitivity in V/g).
G_RANGES = {
    0: (1.5, 0.800),
    1: (2.0, 0.600),
    2: (4.0, 0.300),
    3: (6.0, 0.200),
}

#: The range the paper used.
DEFAULT_G_RANGE = 4.0


def g_range_code(g_range: float) -> int:
    """Return the g-select code (0..3) for a range in g (1.5, 2, 4 or 6).

    >>> g_range_code(4.0)
    2
    """
    for code, (rng, _) in G_RANGES.items():
        if abs(rng - float(g_range)) < 1e-9:
            return code
    raise ValueError(f'g_range must be one of 1.5, 2, 4, 6, not {g_range!r}')


def nominal_counts_per_g(g_range: float = DEFAULT_G_RANGE) -> float:
    """Datasheet sensitivity in 8-bit counts per g for a range in g.

    >>> round(nominal_counts_per_g(4.0), 2)
    23.27
    """
    _, volts_per_g = G_RANGES[g_range_code(g_range)]
    return volts_per_g / ADC_VOLTS_PER_COUNT


#: Units the calibrator takes its input in: ZSTAR counts (or any integer ADC counts), g, or
#: m/s^2 (REP-145, what an IMU driver publishes on ``imu/data_raw``).
INPUT_UNITS = ('counts', 'g', 'm/s^2')


def units_per_g(units: str) -> float:
    """Return how many input units one g is for a physical unit (``g`` 1, ``m/s^2`` 9.80665).

    >>> units_per_g('m/s^2')
    9.80665

    Raises
    ------
    ValueError
        For ``counts`` (a count's size is the sensor's, given by its profile) or an
        unknown unit.
    """
    if units == 'g':
        return 1.0
    if units == 'm/s^2':
        return STANDARD_GRAVITY
    raise ValueError(f"units_per_g needs 'g' or 'm/s^2', got {units!r}")


def window_samples(window_seconds: float, rate_hz: float) -> int:
    """Return the detector window in samples that spans ``window_seconds`` at ``rate_hz``.

    At least 2 samples (the detector's minimum), at most 100000 (an hour at a stamp rate
    of 1 GHz, stamps 1 ns apart, is 100000 too). ValueError unless both are positive and
    their product finite.

    >>> window_samples(2.0, 20.0), window_samples(2.0, 100.0), window_samples(2.0, 1000.0)
    (40, 200, 2000)
    """
    seconds, rate = float(window_seconds), float(rate_hz)
    if not (seconds > 0 and rate > 0 and math.isfinite(seconds * rate)):
        raise ValueError(f'need window_seconds > 0 and rate_hz > 0, got {window_seconds!r}, '
                         f'{rate_hz!r}')
    return int(min(100000, max(2, round(seconds * rate))))
