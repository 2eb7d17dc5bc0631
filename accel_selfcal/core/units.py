"""Units and the ZSTAR / MMA7260Q constants, in one place."""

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


def g_range_code(g_range):
    """Return the g-select code (0..3) for a range in g (1.5, 2, 4 or 6).

    >>> g_range_code(4.0)
    2
    """
    for code, (rng, _) in G_RANGES.items():
        if abs(rng - float(g_range)) < 1e-9:
            return code
    raise ValueError(f'g_range must be one of 1.5, 2, 4, 6, not {g_range!r}')


def nominal_counts_per_g(g_range=DEFAULT_G_RANGE):
    """Datasheet sensitivity in 8-bit counts per g for a range in g.

    >>> round(nominal_counts_per_g(4.0), 2)
    23.27
    """
    _, volts_per_g = G_RANGES[g_range_code(g_range)]
    return volts_per_g / ADC_VOLTS_PER_COUNT
