/*
 * accel_fw.c: activity detector (Gietzelt 2008 eq. 2-3), online median self-calibration
 * (section III.A) and the apply step, in integer arithmetic. See ../README.md.
 */
#include "accel_fw.h"

/* ---- small integer helpers (no 64-bit types: the 8-bit part has none worth using) ---- */

/*
 * Every product goes through mul16: four 8 x 8 products (the HCS08's MUL instruction), so
 * the image calls no compiler library routine (SDCC's s08 library is not reentrant,
 * and this code is compiled --stack-auto).
 */
static uint32_t mul16(uint16_t a, uint16_t b)
{
#ifndef __SDCC
    return (uint32_t)a * b;    /* 32-bit cores multiply natively; same result */
#else
    uint8_t al = (uint8_t)a, ah = (uint8_t)(a >> 8);
    uint8_t bl = (uint8_t)b, bh = (uint8_t)(b >> 8);
    uint32_t r = (uint16_t)(ah * bh);
    uint16_t mid1 = (uint16_t)(ah * bl);
    uint16_t mid2 = (uint16_t)(al * bh);
    r <<= 16;
    r += (uint16_t)(al * bl);
    r += (uint32_t)mid1 << 8;
    r += (uint32_t)mid2 << 8;
    return r;
#endif
}

/* a * b = hi * 2^16 + lo (48 bits; a 32-bit, b 16-bit); one level of calls (mul16). */
static uint32_t mul32x16(uint32_t a, uint16_t b, uint16_t *lo)
{
    uint32_t l = mul16((uint16_t)(a & 0xFFFFu), b);
    *lo = (uint16_t)(l & 0xFFFFu);
    return mul16((uint16_t)(a >> 16), b) + (l >> 16);
}

/* a * b, saturated at 0xFFFFFFFF. Flat (calls mul16 only): it sits on the deepest call
 * chain (learn_length), so one frame less is RAM the S08 needs. */
static uint32_t mul32x16_sat(uint32_t a, uint16_t b)
{
    uint32_t lo = mul16((uint16_t)(a & 0xFFFFu), b);
    uint32_t hi = mul16((uint16_t)(a >> 16), b) + (lo >> 16);
    if (hi > 0xFFFFu) {
        return 0xFFFFFFFFu;
    }
    return (hi << 16) | (lo & 0xFFFFu);
}

/* 1 when a * b >= c * d (exact, 48 bits). */
static uint8_t ge_products(uint32_t a, uint16_t b, uint32_t c, uint16_t d)
{
    uint16_t xl, yl;
    uint32_t xh = mul32x16(a, b, &xl);
    uint32_t yh = mul32x16(c, d, &yl);
    if (xh != yh) {
        return xh > yh;
    }
    return xl >= yl;
}

/* floor(sqrt(x)); *rem = x - result^2. */
static uint16_t isqrt32(uint32_t x, uint32_t *rem)
{
    uint32_t res = 0;
    uint32_t bit = (uint32_t)1 << 30;
    while (bit > x) {
        bit >>= 2;
    }
    while (bit) {
        if (x >= res + bit) {
            x -= res + bit;
            res = (res >> 1) + bit;
        } else {
            res >>= 1;
        }
        bit >>= 2;
    }
    *rem = x;
    return (uint16_t)res;
}

/* floor(sqrt(x)) for 16-bit x (the common case: samples near the median); *rem likewise. */
static uint8_t isqrt16(uint16_t x, uint16_t *rem)
{
    uint16_t res = 0;
    uint16_t bit = (uint16_t)1 << 14;
    while (bit > x) {
        bit >>= 2;
    }
    while (bit) {
        if (x >= res + bit) {
            x -= res + bit;
            res = (res >> 1) + bit;
        } else {
            res >>= 1;
        }
        bit >>= 2;
    }
    *rem = x;
    return (uint8_t)res;
}

/* sqrt(x) rounded to nearest (16-bit arithmetic when x fits: same result, fewer cycles). */
static uint16_t isqrt_round(uint32_t x)
{
    if (x <= 0xFFFFu) {
        uint16_t rem16;
        uint8_t r8 = isqrt16((uint16_t)x, &rem16);
        return (rem16 > r8) ? (uint16_t)(r8 + 1) : r8;
    } else {
        uint32_t rem;
        uint16_t r = isqrt32(x, &rem);
        return (rem > r) ? (uint16_t)(r + 1) : r;
    }
}

/*
 * floor((num << shift) / den), bit-serial; the quotient must fit 32 bits, den > 0. The
 * dividend's bits come from its top, one shift per step (a variable shift of a 32-bit
 * value is a loop on the HCS08: taking bit i - shift directly cost up to 31 of them per
 * step).
 */
static uint32_t div_shift(uint32_t num, uint8_t shift, uint32_t den)
{
    uint32_t q = 0;
    uint32_t rem = 0;
    uint8_t i;
    for (i = (uint8_t)(32 + shift); i; i--) {
        uint8_t carry = (uint8_t)(rem >> 31);
        rem = (rem << 1) | (num >> 31);
        num <<= 1;
        q <<= 1;
        if (carry || rem >= den) {
            rem -= den;
            q |= 1u;
        }
    }
    return q;
}

/* round(2^FW_Q * num / den) for 0 <= num <= den, den > 0 (both in half counts). */
static int16_t ratio_q(uint16_t num, uint16_t den)
{
    uint32_t n = ((uint32_t)num << (FW_Q + 1)) + den;
    return (int16_t)div_shift(n, 0, 2u * (uint32_t)den);
}

/* floor((x + 128) / 256) for any sign, saturated to int16. */
static int16_t round_shift8(int32_t x)
{
    int32_t y = x + 128;
    int32_t r = (y >= 0) ? (y >> 8) : -(int32_t)((uint32_t)(-y + 255) >> 8);
    if (r > 32767) {
        return 32767;
    }
    if (r < -32768) {
        return -32768;
    }
    return (int16_t)r;
}

/* ---- state ---- */

FW_CONFIG_STORAGE fw_config fw_cfg FW_CONFIG_INIT;
FW_STATE_STORAGE fw_state fw;

void fw_init(void)
{
    uint8_t *p = (uint8_t *)&fw;
    uint16_t i;
    uint8_t ax;
    for (i = 0; i < sizeof(fw); i++) {
        p[i] = 0;
    }
    for (ax = 0; ax < FW_AXES; ax++) {
        fw.med2[ax] = (int16_t)fw_cfg.prior_zero2;
    }
    fw.k = fw_cfg.prior_k;
}

/* ---- the online median (per axis) ---- */

#define FINE_N ((uint16_t)FW_FINE_BINS)
#define COARSE_OF(v, g) ((uint8_t)(((uint16_t)(v) + FINE_N - (g)) >> FW_FINE_SHIFT))
#define FINE_OF(v, g) ((uint8_t)(((uint16_t)(v) + FINE_N - (g)) & (FINE_N - 1u)))
#define VALUE_OF(c, f, g) ((int16_t)(((int16_t)(c) << FW_FINE_SHIFT) + (f) - FINE_N + (g)))

static uint16_t coarse_total(const uint16_t *coarse)
{
    uint16_t n = 0;
    uint8_t c;
    for (c = 0; c < FW_COARSE_BINS; c++) {
        n += coarse[c];
    }
    return n;
}

/* Halve every count of one axis (before a count could overflow 16 bits). */
static void halve_axis(uint8_t ax)
{
    uint8_t c;
    for (c = 0; c < FW_COARSE_BINS; c++) {
        fw.coarse[ax][c] >>= 1;
    }
    for (c = 0; c < FW_FINE_BINS; c++) {
        fw.fine[ax][c] >>= 1;
    }
    fw.n_above[ax] >>= 1;
}

/* The first coarse bin whose cumulative count reaches half; *below: the count before it. */
static uint8_t median_bin(const uint16_t *coarse, uint16_t half, uint16_t *below)
{
    uint16_t cum = 0;
    uint8_t cm;
    for (cm = 0; cm < FW_COARSE_BINS - 1; cm++) {
        if ((uint16_t)(cum + coarse[cm]) >= half) {
            break;
        }
        cum += coarse[cm];
    }
    *below = cum;
    return cm;
}

/* Count one active window on one axis: coarse (always exact), then fine for the bin
 * that now holds the median (refined from now on if the median left the old one). */
static void median_count(uint8_t ax)
{
    uint8_t w = fw_cfg.window;
    uint8_t g = fw.grid[ax];
    uint16_t *coarse = fw.coarse[ax];
    const uint8_t *p;
    uint16_t n, below;
    uint8_t i, c, cm;

    if ((uint32_t)coarse_total(coarse) + w > 0xFFFFu) {
        halve_axis(ax);
    }
    for (i = 0, p = &fw.buf[0][ax]; i < w; i++, p += FW_AXES) {
        coarse[COARSE_OF(*p, g)]++;
    }
    n = coarse_total(coarse);
    cm = median_bin(coarse, (uint16_t)((n >> 1) + (n & 1u)), &below);
    if (cm != fw.fine_bin[ax]) {
        for (i = 0; i < FW_FINE_BINS; i++) {
            fw.fine[ax][i] = 0;
        }
        fw.fine_bin[ax] = cm;
        fw.n_above[ax] = 0;
        fw.above_min[ax] = 0xFF;
        if (fw.moves < 0xFF) {
            fw.moves++;
        }
    }
    for (i = 0, p = &fw.buf[0][ax]; i < w; i++, p += FW_AXES) {
        uint8_t v = *p;
        c = COARSE_OF(v, g);
        if (c == cm) {
            fw.fine[ax][FINE_OF(v, g)]++;
        } else if (c > cm) {
            fw.n_above[ax]++;
            if (v < fw.above_min[ax]) {
                fw.above_min[ax] = v;
            }
        }
    }
}

/* The median of one axis from its histograms (2 x median in med2); 1 when exact. */
static uint8_t median_value(uint8_t ax)
{
    uint8_t g = fw.grid[ax];
    const uint16_t *coarse = fw.coarse[ax];
    const uint16_t *fine = fw.fine[ax];
    uint16_t n = coarse_total(coarse);
    uint16_t half = (uint16_t)((n >> 1) + (n & 1u));   /* 2 c >= n  <=>  c >= half */
    uint16_t cum, k, f, cumf;
    uint8_t cm = fw.fine_bin[ax];
    uint8_t j, exact;
    int16_t v1, v2;

    median_bin(coarse, half, &cum);
    k = coarse[cm];
    f = 0;
    for (j = 0; j < FW_FINE_BINS; j++) {
        f += fine[j];
    }
    if (f == 0) {
        /* nothing refined yet (only after a halving): the bin's centre */
        fw.med2[ax] = (int16_t)(2 * VALUE_OF(cm, 0, g) + FINE_N - 1);
        return 0;
    }
    exact = (f == k);
    cumf = 0;
    for (j = 0; j < FW_FINE_BINS - 1; j++) {
        cumf += fine[j];
        if (exact) {
            if ((uint16_t)(cum + cumf) >= half) {
                break;
            }
        } else {
            /* scaled, the refined samples standing for all k of the bin:
             * cumf k >= (n - 2 cum) f / 2, with n - 2 cum = 2 q + b */
            uint16_t r2 = (uint16_t)((uint16_t)(n - cum) - cum);
            if (mul16(cumf, k) >= mul16((uint16_t)(r2 >> 1), f) + ((r2 & 1u) ? (f >> 1) : 0)) {
                break;
            }
        }
    }
    if (j == FW_FINE_BINS - 1) {
        cumf = f;
    }
    v1 = VALUE_OF(cm, j, g);
    v2 = v1;
    if (exact && !(n & 1u) && (uint16_t)(cum + cumf) == half) {
        /* even count split after v1: the mean of the two middle values */
        uint8_t nxt;
        for (nxt = (uint8_t)(j + 1); nxt < FW_FINE_BINS; nxt++) {
            if (fine[nxt]) {
                break;
            }
        }
        if (nxt < FW_FINE_BINS) {
            v2 = VALUE_OF(cm, nxt, g);
        } else if (fw.n_above[ax]) {
            uint16_t above = (uint16_t)(n - cum - k);
            v2 = fw.above_min[ax];
            exact = (fw.n_above[ax] == above);
        } else {
            exact = 0;
        }
    }
    fw.med2[ax] = (int16_t)(v1 + v2);
    return exact;
}

/* ---- step 2: the mean length, accumulated at each window's median ---- */

/* First active window: shift each axis's grid so that the window's mean sits mid-bin. */
static void start_grid(void)
{
    uint8_t ax, i;
    uint8_t w = fw_cfg.window;
    for (ax = 0; ax < FW_AXES; ax++) {
        uint16_t s = 0;
        uint8_t mean;
        for (i = 0; i < w; i++) {
            s += fw.buf[i][ax];
        }
        s += w / 2;
        for (mean = 0; s >= w; mean++) {   /* round(s / w) by subtraction: < 256 steps */
            s -= w;
        }
        fw.grid[ax] = (uint8_t)((mean - FINE_N / 2) & (FINE_N - 1u));
        fw.fine_bin[ax] = COARSE_OF(mean, fw.grid[ax]);
        fw.above_min[ax] = 0xFF;
    }
}

/* Step 1 on one active window: the three medians (old: the medians before). */
static void learn_median(int16_t *old)
{
    uint8_t ax;
    if (fw.active_windows == 0) {
        start_grid();
    }
    fw.exact = 0;
    for (ax = 0; ax < FW_AXES; ax++) {
        old[ax] = fw.med2[ax];
        median_count(ax);
        if (median_value(ax)) {
            fw.exact |= (uint8_t)(1u << ax);
        }
    }
    if (fw.active_windows < 0xFFFF) {
        fw.active_windows++;
    }
}

#if FW_CLUSTERS > 0
/* |a - b| of two 16-bit values, squared (32 bits). */
static uint32_t sqdiff(uint16_t a, uint16_t b)
{
    uint16_t d = (uint16_t)(a >= b ? a - b : b - a);
    return mul16(d, d);
}

/* round(2^shift num / den), den > 0 (the quotient must fit 32 bits). */
static uint32_t div_round(uint32_t num, uint8_t shift, uint32_t den)
{
    return (div_shift(num, (uint8_t)(shift + 1), den) + 1u) >> 1;
}

/* The cluster's centroid, 64 x mean a per axis (1/64 counts, <= 16320). */
static void cluster_mean(const fw_cluster *c, uint16_t *mu)
{
    uint8_t ax;
    for (ax = 0; ax < FW_AXES; ax++) {
        mu[ax] = (uint16_t)div_round(c->sum[ax], 6, c->n);
    }
}

/*
 * The cluster's centroid mu (1/64 counts) and mean squared spread about it, v (1/4096
 * counts^2): phi(m)^2 = ||mu - m||^2 + v is the cluster's mean ||a - m||^2, exactly up to
 * rounding.
 */
static void cluster_moments(fw_cluster *c)
{
    uint32_t ms = div_round(c->sq, 12, c->n);   /* 4096 mean ||a - 128||^2 */
    uint32_t m0 = 0;
    uint8_t ax;
    cluster_mean(c, c->mu);
    for (ax = 0; ax < FW_AXES; ax++) {
        m0 += sqdiff(c->mu[ax], 64u * 128u);
    }
    c->v = ms > m0 ? ms - m0 : 0;
}

/* The cluster's model length phi(m) = sqrt(||mu - m||^2 + v) at 2m = med2, 1/64 counts. */
static uint16_t cluster_phi(const uint16_t *mu, uint32_t v, const int16_t *med2)
{
    uint8_t ax;
    for (ax = 0; ax < FW_AXES; ax++) {
        v += sqdiff(mu[ax], (uint16_t)(32 * med2[ax]));
    }
    return isqrt_round(v);
}

/* Halve every sum of step 2: the lengths, their count and bound, every cluster. */
static void halve_length(void)
{
    uint8_t c, ax;
    fw.len_sum >>= 1;
    fw.len_n >>= 1;
    fw.len_err >>= 1;
    for (c = 0; c < fw.n_cl; c++) {
        fw.cl[c].n >>= 1;
        fw.cl[c].sq >>= 1;
        for (ax = 0; ax < FW_AXES; ax++) {
            fw.cl[c].sum[ax] >>= 1;
        }
        cluster_moments(&fw.cl[c]);
    }
}

/*
 * The median moved from old to med2: move len_sum by the model's change of the summed
 * length, sum over clusters of n (phi(new) - phi(old)), in 1/16 counts.
 */
static void move_length(const int16_t *old)
{
    uint8_t c;
    int32_t delta = 0;
    for (c = 0; c < fw.n_cl; c++) {
        const fw_cluster *cl = &fw.cl[c];
        uint16_t p1 = cluster_phi(cl->mu, cl->v, fw.med2);
        uint16_t p0 = cluster_phi(cl->mu, cl->v, old);
        uint32_t t = mul16(cl->n, (uint16_t)(p1 >= p0 ? p1 - p0 : p0 - p1));
        t = (t + 2u) >> 2;                           /* 1/64 -> 1/16 counts */
        if (t > 0x0FFFFFFFu) {           /* FW_CLUSTERS <= 8 of them fit int32 */
            t = 0x0FFFFFFFu;
        }
        delta += (p1 >= p0) ? (int32_t)t : -(int32_t)t;
    }
    if (delta >= 0) {
        fw.len_sum = (fw.len_sum > 0xFFFFFFFFu - (uint32_t)delta) ? 0xFFFFFFFFu
                                                                 : fw.len_sum + (uint32_t)delta;
    } else {
        fw.len_sum = ((uint32_t)-delta > fw.len_sum) ? 0 : fw.len_sum - (uint32_t)-delta;
    }
}

/*
 * dst = src (add = 0: sums and moments copied) or dst += src (add = 1: the sums added,
 * the moments derived again), field by field: SDCC 4.2's -ms08 code for a struct
 * assignment from a --stack-auto local into the global array stored zeros (the HCS08
 * simulator run of this build showed it; the host build was right).
 */
static void cluster_merge(fw_cluster *dst, const fw_cluster *src, uint8_t add)
{
    uint8_t ax;
    if (!add) {
        dst->n = src->n;
        dst->sq = src->sq;
        dst->v = src->v;
        for (ax = 0; ax < FW_AXES; ax++) {
            dst->sum[ax] = src->sum[ax];
            dst->mu[ax] = src->mu[ax];
        }
        return;
    }
    dst->n += src->n;
    dst->sq += src->sq;
    for (ax = 0; ax < FW_AXES; ax++) {
        dst->sum[ax] += src->sum[ax];
    }
    cluster_moments(dst);
}

/*
 * The window in buf becomes a cluster of its own; when all FW_CLUSTERS are in use, the two
 * closest of the FW_CLUSTERS + 1 (squared distance of the centroids) are merged first.
 */
static void cluster_add(void)
{
    uint8_t w = fw_cfg.window;
    fw_cluster nw;
    uint8_t i, j, ax, bi = 0, bj = 1;
    uint32_t dmin = 0xFFFFFFFFu;
    nw.n = w;
    nw.sq = 0;
    for (ax = 0; ax < FW_AXES; ax++) {
        nw.sum[ax] = 0;
    }
    for (i = 0; i < w; i++) {
        for (ax = 0; ax < FW_AXES; ax++) {
            uint8_t v = fw.buf[i][ax];
            uint8_t d = (uint8_t)(v >= 128 ? v - 128 : 128 - v);
            nw.sum[ax] += v;
            nw.sq += (uint16_t)(d * d);
        }
    }
    cluster_moments(&nw);
    if (fw.n_cl < FW_CLUSTERS) {
        cluster_merge(&fw.cl[fw.n_cl], &nw, 0);
        fw.n_cl++;
        return;
    }
    /* the closest pair of centroids among the clusters (0..FW_CLUSTERS-1) and the window */
    for (i = 0; i < FW_CLUSTERS; i++) {
        for (j = (uint8_t)(i + 1); j <= FW_CLUSTERS; j++) {
            const uint16_t *mj = (j == FW_CLUSTERS) ? nw.mu : fw.cl[j].mu;
            uint32_t d = 0;
            for (ax = 0; ax < FW_AXES; ax++) {
                d += sqdiff(fw.cl[i].mu[ax], mj[ax]);
            }
            if (d < dmin) {
                dmin = d;
                bi = i;
                bj = j;
            }
        }
    }
    if (bj == FW_CLUSTERS) {
        cluster_merge(&fw.cl[bi], &nw, 1);
    } else {
        cluster_merge(&fw.cl[bi], &fw.cl[bj], 1);
        cluster_merge(&fw.cl[bj], &nw, 0);
    }
}
#endif

/* Step 2 on one active window: L = mean ||a - m|| over the active samples. */
static void learn_length(const int16_t *old)
{
    uint8_t ax, i;
    uint8_t w = fw_cfg.window;

#if FW_CLUSTERS > 0
    {
        /* halve every sum of step 2 together (L is kept, up to rounding) before a sum could
         * overflow: a cluster stays below 2^15 samples, so that two merged fit 16 bits */
        uint8_t big = (uint8_t)(fw.len_sum > 0xF0000000u || fw.len_n > 0x007FFFFFu);
        for (i = 0; i < fw.n_cl; i++) {
            if ((uint32_t)fw.cl[i].n + w > 0x7FFFu) {
                big = 1;
            }
        }
        if (big) {
            halve_length();
        }
    }
#else
    if (fw.len_sum > 0xF0000000u || fw.len_n > 0x007FFFFFu) {
        fw.len_sum >>= 1;
        fw.len_n >>= 1;
        fw.len_err >>= 1;
    }
#endif
    if (fw.len_n) {
        /* the sums so far: for each sample | ||a - m'|| - ||a - m|| | <= ||m' - m|| <=
         * |dx| + |dy| + |dz|; the lagged sum is off by at most that per sample, and the
         * model's correction (FW_CLUSTERS) changes each sample's term by at most the same
         * (phi is 1-Lipschitz), so the bound on |len_sum - exact sum at the new median|
         * grows by n (|dx| + |dy| + |dz|), twice that with the correction, plus its
         * rounding (1/64 count per sample and move, counted as 1/16). */
        uint16_t l1 = 0;
        uint32_t add;
        for (ax = 0; ax < FW_AXES; ax++) {
            int16_t d = (int16_t)(fw.med2[ax] - old[ax]);
            l1 += (uint16_t)(d < 0 ? -d : d);
        }
#if FW_CLUSTERS > 0
        if (l1) {
            move_length(old);
            l1 = (uint16_t)(2u * l1);
        }
#endif
        add = mul32x16_sat(fw.len_n, l1);                /* half counts */
        add = (add > 0x1FFFFFFFu) ? 0xFFFFFFFFu : add << 3;   /* 1/16 counts */
#if FW_CLUSTERS > 0
        if (l1 && add < 0xFFFFFFFFu - fw.len_n) {
            add += fw.len_n;
        }
#endif
        fw.len_err = (fw.len_err > 0xFFFFFFFFu - add) ? 0xFFFFFFFFu : fw.len_err + add;
    }
    for (i = 0; i < w; i++) {
        const uint8_t *row = fw.buf[i];
        uint32_t s = 0;
        for (ax = 0; ax < FW_AXES; ax++) {
            int16_t d = (int16_t)(2 * (int16_t)row[ax] - fw.med2[ax]);
            uint16_t ad = (uint16_t)(d < 0 ? -d : d);
            if (ad < 256) {
                s += (uint16_t)((uint8_t)ad * (uint8_t)ad);   /* 8 x 8: MUL */
            } else {
                s += mul16(ad, ad);
            }
        }
        /* 16 ||a - m|| = sqrt(64 sum (2a - 2m)^2) */
        fw.len_sum += isqrt_round(s * 64u);
        fw.len_n++;
    }
#if FW_CLUSTERS > 0
    cluster_add();
#endif
}

/* Step 3 and the map: a''' = (a - m) / (2L) + off, once warm. */
static void make_map(void)
{
    uint8_t ax;
    if (fw.active_windows >= fw_cfg.warmup && fw.len_sum > 0) {
        uint8_t x = 0, y = 1, z = 2, t;
        int16_t *m = fw.med2;
        uint16_t span;
        /* stable order by decreasing median: x largest, z smallest (ties: axis order) */
        if (m[y] > m[x]) {
            t = x; x = y; y = t;
        }
        if (m[z] > m[y]) {
            t = y; y = z; z = t;
            if (m[y] > m[x]) {
                t = x; x = y; y = t;
            }
        }
        for (ax = 0; ax < FW_AXES; ax++) {
            fw.off[ax] = 0;
        }
        span = (uint16_t)(m[x] - m[z]);
        if (span) {
            fw.off[x] = ratio_q((uint16_t)(m[x] - m[y]), span);
            fw.off[z] = (int16_t)-ratio_q((uint16_t)(m[y] - m[z]), span);
        }
        /* k = 2^(FW_Q+7) / (2L) with 2L = 2 len_sum / (16 len_n): 2^20 len_n / len_sum */
        fw.k = (div_shift(fw.len_n, 21, fw.len_sum) + 1u) >> 1;
        fw.have_map = 1;
    }
}

/* ---- the detector: close one window ---- */

/* sum_k |W a_k - S| over the window, one axis (S the window sum): exact integers. */
static uint32_t axis_deviation(uint8_t ax)
{
    uint8_t w = fw_cfg.window;
    uint16_t s = 0;
    uint32_t d = 0;
    uint8_t i;
    const uint8_t *p;
    for (i = 0, p = &fw.buf[0][ax]; i < w; i++, p += FW_AXES) {
        s += *p;
    }
    for (i = 0, p = &fw.buf[0][ax]; i < w; i++, p += FW_AXES) {
        uint16_t wa = (uint16_t)(w * *p);   /* 8 x 8: the MUL instruction */
        d += (wa >= s) ? (uint16_t)(wa - s) : (uint16_t)(s - wa);
    }
    return d;
}

static uint8_t close_window(void)
{
    uint32_t dev = 0, dev_s;
    uint8_t ax, active;

    for (ax = 0; ax < FW_AXES; ax++) {
        dev += axis_deviation(ax);   /* D_i = 3 W^2 m_i: exact */
    }
    /* the reference m: running mean of D_i (this window included), or forgetting */
    if (fw_cfg.horizon && fw.n_windows >= fw_cfg.horizon) {
        uint32_t drop = div_shift(fw.t_sum + fw_cfg.horizon / 2, 0, fw_cfg.horizon);
        fw.t_sum = fw.t_sum - drop + dev;
    } else {
        if (fw.n_windows == 0xFFFF || fw.t_sum > 0x7FFFFFFFu) {
            fw.n_windows >>= 1;
            fw.t_sum >>= 1;
        }
        fw.n_windows++;
        fw.t_sum += dev;
    }
    dev_s = mul32x16_sat(dev, fw_cfg.s_den);   /* exact: dev s_den < 2^32 (accel_fw.h) */
    /* m > min_m  <=>  16 t_sum > min_d16 n */
    if (!ge_products(fw_cfg.min_d16, fw.n_windows, fw.t_sum, 16)) {
        /* judged against m: active <=> D_i s_den n >= s_num t_sum */
        active = (uint8_t)(fw.t_sum > 0 && ge_products(dev_s, fw.n_windows,
                                                        fw.t_sum, fw_cfg.s_num));
    } else {
        /* judged against the floor: active <=> 16 D_i s_den >= s_num min_d16 */
        active = (uint8_t)(fw_cfg.min_d16 > 0 && ge_products(dev_s, 16,
                                                           fw_cfg.min_d16, fw_cfg.s_num));
    }
    fw.last_active = active;
    fw.fill = 0;
    return active;
}

/* The apply step: ((2a - 2m) k + 128) >> 8 + off, Q10. */
static int16_t apply_axis(uint8_t v, uint8_t ax)
{
    /* the map's zero is the median (refreshed with it at every active window once warm) */
    int16_t zero2 = fw.have_map ? fw.med2[ax] : (int16_t)fw_cfg.prior_zero2;
    int16_t d = (int16_t)(2 * (int16_t)v - zero2);
    uint16_t ad = (uint16_t)(d < 0 ? -d : d);
    /* |d| k < 2^31: k <= 2^21 (2L >= 1/16 count), |d| <= 510 */
    int32_t prod = (int32_t)mul32x16_sat(fw.k, ad);
    return round_shift8((d < 0 ? -prod : prod) + (int32_t)((uint32_t)(int32_t)fw.off[ax] << 8));
}

uint8_t fw_sample(uint8_t x, uint8_t y, uint8_t z, int16_t *out)
{
    uint8_t ax;
    uint8_t *row = fw.buf[fw.fill];
    row[0] = x;
    row[1] = y;
    row[2] = z;
    fw.fill++;
    fw.closed = 0;
    /* (a window longer than the buffer closes at FW_MAX_WINDOW: never past the buffer) */
    if (fw.fill >= fw_cfg.window || fw.fill >= FW_MAX_WINDOW) {
        /* one after the other, not nested: the deepest stack is the deepest of them */
        if (close_window()) {
            int16_t old[FW_AXES];
            learn_median(old);
            learn_length(old);
            make_map();
        }
        fw.closed = 1;
    }
    for (ax = 0; ax < FW_AXES; ax++) {
        out[ax] = apply_axis(row[ax], ax);
    }
    return fw.last_active;
}
