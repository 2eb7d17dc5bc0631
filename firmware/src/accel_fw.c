/*
 * accel_fw.c: activity detector (Gietzelt 2008 eq. 2-3), online median self-calibration
 * (section III.A) and the apply step, in integer arithmetic. See ../README.md.
 */
#include "accel_fw.h"

/* ---- small integer helpers (no 64-bit types: the 8-bit part has none worth using) ---- */

/* a * b as a 48-bit number (hi: bits 16..47, lo: bits 0..15). */
typedef struct {
    uint32_t hi;
    uint16_t lo;
} u48;

static u48 mul32x16(uint32_t a, uint16_t b)
{
    u48 r;
    uint32_t lo = (a & 0xFFFFu) * (uint32_t)b;
    uint32_t hi = (a >> 16) * (uint32_t)b;
    r.hi = hi + (lo >> 16);
    r.lo = (uint16_t)(lo & 0xFFFFu);
    return r;
}

/* 1 when x >= y. */
static uint8_t ge48(u48 x, u48 y)
{
    if (x.hi != y.hi) {
        return x.hi > y.hi;
    }
    return x.lo >= y.lo;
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

/* sqrt(x) rounded to nearest. */
static uint16_t isqrt_round(uint32_t x)
{
    uint32_t rem;
    uint16_t r = isqrt32(x, &rem);
    return (rem > r) ? (uint16_t)(r + 1) : r;
}

/* sqrt(x) rounded up (for error bounds). */
static uint16_t isqrt_ceil(uint32_t x)
{
    uint32_t rem;
    uint16_t r = isqrt32(x, &rem);
    return rem ? (uint16_t)(r + 1) : r;
}

/* floor((num << shift) / den), bit-serial; the quotient must fit 32 bits, den > 0. */
static uint32_t div_shift(uint32_t num, uint8_t shift, uint32_t den)
{
    uint32_t q = 0;
    uint32_t rem = 0;
    int8_t i;
    for (i = (int8_t)(31 + shift); i >= 0; i--) {
        uint8_t carry = (uint8_t)(rem >> 31);
        uint8_t bit = (i >= (int8_t)shift) ? (uint8_t)((num >> (uint8_t)(i - shift)) & 1u) : 0;
        rem = (rem << 1) | bit;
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
    return (int16_t)(n / (2u * (uint32_t)den));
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

void fw_init(fw_state *st, const fw_config *cfg)
{
    uint8_t *p = (uint8_t *)st;
    uint16_t i;
    uint8_t ax;
    for (i = 0; i < sizeof(*st); i++) {
        p[i] = 0;
    }
    for (ax = 0; ax < FW_AXES; ax++) {
        st->zero2[ax] = (int16_t)cfg->prior_zero2;
        st->med2[ax] = (int16_t)cfg->prior_zero2;
    }
    st->k = cfg->prior_k;
}

uint16_t fw_mean_length16(const fw_state *st)
{
    if (st->len_n == 0) {
        return 0;
    }
    return (uint16_t)((st->len_sum + st->len_n / 2) / st->len_n);
}

/* ---- the online median (per axis) ---- */

#define FINE_N ((uint16_t)FW_FINE_BINS)
#define COARSE_OF(v, g) ((uint8_t)(((uint16_t)(v) + FINE_N - (g)) >> FW_FINE_SHIFT))
#define FINE_OF(v, g) ((uint8_t)(((uint16_t)(v) + FINE_N - (g)) & (FINE_N - 1u)))
#define VALUE_OF(c, f, g) ((int16_t)(((int16_t)(c) << FW_FINE_SHIFT) + (f) - FINE_N + (g)))

static void halve_axis(fw_state *st, uint8_t ax)
{
    uint8_t c;
    uint16_t n = 0;
    for (c = 0; c < FW_COARSE_BINS; c++) {
        st->coarse[ax][c] >>= 1;
        n += st->coarse[ax][c];
    }
    for (c = 0; c < FW_FINE_BINS; c++) {
        st->fine[ax][c] >>= 1;
    }
    st->n_above[ax] >>= 1;
    st->n_med[ax] = n;
}

/* Learn one active window on one axis; return 1 when the median is exact. */
static uint8_t median_axis(fw_state *st, const fw_config *cfg, uint8_t ax)
{
    uint8_t w = cfg->window;
    uint8_t g = st->grid[ax];
    uint16_t *coarse = st->coarse[ax];
    uint16_t *fine = st->fine[ax];
    uint16_t n, cum, k, f, above, cumf;
    uint8_t i, c, cm, j;
    int16_t v1, v2;
    uint8_t exact;

    if ((uint32_t)st->n_med[ax] + w > 0xFFFFu) {
        halve_axis(st, ax);
    }
    /* pass 1: the coarse histogram (always exact) */
    for (i = 0; i < w; i++) {
        coarse[COARSE_OF(st->buf[i][ax], g)]++;
    }
    n = (uint16_t)(st->n_med[ax] + w);
    st->n_med[ax] = n;
    /* the coarse bin holding the median: first with 2 cum >= n */
    cum = 0;
    for (cm = 0; cm < FW_COARSE_BINS - 1; cm++) {
        if (2u * ((uint32_t)cum + coarse[cm]) >= n) {
            break;
        }
        cum += coarse[cm];
    }
    if (cm != st->fine_bin[ax]) {
        /* the median left the refined bin: refine the new one from now on */
        for (j = 0; j < FW_FINE_BINS; j++) {
            fine[j] = 0;
        }
        st->fine_bin[ax] = cm;
        st->n_above[ax] = 0;
        st->above_min[ax] = 0xFF;
        if (st->moves < 0xFF) {
            st->moves++;
        }
    }
    /* pass 2: the fine histogram of the median's coarse bin, and what lies above it */
    for (i = 0; i < w; i++) {
        uint8_t v = st->buf[i][ax];
        c = COARSE_OF(v, g);
        if (c == cm) {
            fine[FINE_OF(v, g)]++;
        } else if (c > cm) {
            st->n_above[ax]++;
            if (v < st->above_min[ax]) {
                st->above_min[ax] = v;
            }
        }
    }
    k = coarse[cm];
    f = 0;
    for (j = 0; j < FW_FINE_BINS; j++) {
        f += fine[j];
    }
    above = 0;
    for (c = (uint8_t)(cm + 1); c < FW_COARSE_BINS; c++) {
        above += coarse[c];
    }
    if (f == 0) {
        /* nothing refined yet (only after a halving): the bin's centre */
        st->med2[ax] = (int16_t)(2 * VALUE_OF(cm, 0, g) + FINE_N - 1);
        return 0;
    }
    exact = (f == k);
    cumf = 0;
    for (j = 0; j < FW_FINE_BINS - 1; j++) {
        cumf += fine[j];
        if (exact) {
            if (2u * ((uint32_t)cum + cumf) >= n) {
                break;
            }
        } else {
            /* scaled: the refined samples stand for all k of the bin */
            u48 lhs = mul32x16((uint32_t)cumf * k, 2);
            u48 rhs = mul32x16((uint32_t)n - 2u * cum, f);
            if (ge48(lhs, rhs)) {
                break;
            }
        }
    }
    if (j == FW_FINE_BINS - 1) {
        cumf = f;
    }
    v1 = VALUE_OF(cm, j, g);
    v2 = v1;
    if (exact && 2u * ((uint32_t)cum + cumf) == n) {
        /* even count split after v1: the mean of the two middle values */
        uint8_t nxt;
        for (nxt = (uint8_t)(j + 1); nxt < FW_FINE_BINS; nxt++) {
            if (fine[nxt]) {
                break;
            }
        }
        if (nxt < FW_FINE_BINS) {
            v2 = VALUE_OF(cm, nxt, g);
        } else if (st->n_above[ax]) {
            v2 = st->above_min[ax];
            exact = (st->n_above[ax] == above);
        } else {
            exact = 0;
        }
    }
    st->med2[ax] = (int16_t)(v1 + v2);
    return exact;
}

/* ---- step 2: the mean length, accumulated at each window's median ---- */

/*
 * The median moved from old to st->med2 (half counts). The lengths already summed were
 * taken at earlier medians; | ||a - m'|| - ||a - m|| | <= ||m' - m|| for each of them, so
 * len_err (the bound on |len_sum - exact sum at the current median|) grows by
 * n ||m' - m||. The sums are not re-estimated: on the test vectors the lagged sum is
 * closer to the exact one than first-order or quadratic re-estimates (README).
 */
static void median_moved(fw_state *st, const int16_t *old)
{
    uint32_t d2 = 0, step, add;
    uint8_t ax;
    for (ax = 0; ax < FW_AXES; ax++) {
        int16_t d = (int16_t)(st->med2[ax] - old[ax]);
        d2 += (uint32_t)((int32_t)d * d);
    }
    if (!d2) {
        return;
    }
    step = isqrt_ceil(d2 * 64u);                       /* ||m' - m|| in 1/16 counts */
    add = (st->len_n > 0xFFFFFFFFu / step) ? 0xFFFFFFFFu : st->len_n * step;
    st->len_err = (st->len_err > 0xFFFFFFFFu - add) ? 0xFFFFFFFFu : st->len_err + add;
}

/* ---- the paper's steps 1-3 on one active window ---- */

static void learn(fw_state *st, const fw_config *cfg, const uint16_t *sums)
{
    uint8_t ax, i;
    uint8_t w = cfg->window;
    int16_t old[FW_AXES];

    if (st->active_windows == 0) {
        for (ax = 0; ax < FW_AXES; ax++) {
            /* shift the grid so that this window's mean sits mid-bin */
            uint8_t mean = (uint8_t)((sums[ax] + w / 2) / w);
            st->grid[ax] = (uint8_t)((mean - FINE_N / 2) & (FINE_N - 1u));
            st->fine_bin[ax] = COARSE_OF(mean, st->grid[ax]);
            st->above_min[ax] = 0xFF;
        }
    }
    st->exact = 0;
    for (ax = 0; ax < FW_AXES; ax++) {
        old[ax] = st->med2[ax];
        if (median_axis(st, cfg, ax)) {
            st->exact |= (uint8_t)(1u << ax);
        }
    }
    if (st->active_windows < 0xFFFF) {
        st->active_windows++;
    }
    /* step 2: L = mean ||a - m|| over the active samples */
    if (st->len_sum > 0xF0000000u || st->len_n > 0x007FFFFFu) {
        st->len_sum >>= 1;
        st->len_n >>= 1;
        st->len_err >>= 1;
    }
    if (st->len_n) {
        median_moved(st, old);
    }
    for (i = 0; i < w; i++) {
        uint32_t s = 0;
        for (ax = 0; ax < FW_AXES; ax++) {
            int16_t d = (int16_t)(2 * (int16_t)st->buf[i][ax] - st->med2[ax]);
            s += (uint32_t)((int32_t)d * d);
        }
        /* 16 ||a - m|| = sqrt(64 sum (2a - 2m)^2) */
        st->len_sum += isqrt_round(s * 64u);
        st->len_n++;
    }
    /* the map: a''' = (a - m) / (2L) + off */
    if (st->active_windows >= cfg->warmup && st->len_sum > 0) {
        uint8_t x = 0, y = 1, z = 2, t;
        int16_t *m = st->med2;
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
            st->off[ax] = 0;
            st->zero2[ax] = m[ax];
        }
        span = (uint16_t)(m[x] - m[z]);
        if (span) {
            st->off[x] = ratio_q((uint16_t)(m[x] - m[y]), span);
            st->off[z] = (int16_t)-ratio_q((uint16_t)(m[y] - m[z]), span);
        }
        /* k = 2^(FW_Q+7) / (2L) with 2L = 2 len_sum / (16 len_n): 2^20 len_n / len_sum */
        st->k = (div_shift(st->len_n, 21, st->len_sum) + 1u) >> 1;
        st->have_map = 1;
    }
}

/* ---- the detector: close one window ---- */

static void close_window(fw_state *st, const fw_config *cfg)
{
    uint8_t w = cfg->window;
    uint16_t sums[FW_AXES];
    uint32_t dev = 0;
    uint8_t ax, i, active;
    u48 lhs, rhs;

    for (ax = 0; ax < FW_AXES; ax++) {
        uint16_t s = 0;
        uint32_t d = 0;
        for (i = 0; i < w; i++) {
            s += st->buf[i][ax];
        }
        sums[ax] = s;
        for (i = 0; i < w; i++) {
            uint16_t wa = (uint16_t)w * st->buf[i][ax];
            d += (wa >= s) ? (uint16_t)(wa - s) : (uint16_t)(s - wa);
        }
        dev += d;   /* D_i = 3 W^2 m_i: exact */
    }
    /* the reference m: running mean of D_i (this window included), or forgetting */
    if (cfg->horizon && st->n_windows >= cfg->horizon) {
        uint32_t drop = (st->t_sum + cfg->horizon / 2) / cfg->horizon;
        st->t_sum = st->t_sum - drop + dev;
    } else {
        if (st->n_windows == 0xFFFF || st->t_sum > 0x7FFFFFFFu) {
            st->n_windows >>= 1;
            st->t_sum >>= 1;
        }
        st->n_windows++;
        st->t_sum += dev;
    }
    /* m > min_m  <=>  16 t_sum > min_d16 n */
    lhs = mul32x16(st->t_sum, 16);
    rhs = mul32x16(cfg->min_d16, st->n_windows);
    if (!ge48(rhs, lhs)) {
        /* judged against m: active <=> D_i s_den n >= s_num t_sum */
        active = (uint8_t)(st->t_sum > 0 && ge48(mul32x16(dev * cfg->s_den, st->n_windows),
                                                 mul32x16(st->t_sum, cfg->s_num)));
    } else {
        /* judged against the floor: active <=> 16 D_i s_den >= s_num min_d16 */
        active = (uint8_t)(cfg->min_d16 > 0 && ge48(mul32x16(dev * cfg->s_den, 16),
                                                    mul32x16(cfg->min_d16, cfg->s_num)));
    }
    st->last_active = active;
    if (active) {
        learn(st, cfg, sums);
    }
    st->fill = 0;
}

uint8_t fw_sample(fw_state *st, const fw_config *cfg, uint8_t x, uint8_t y, uint8_t z,
                  int16_t *out)
{
    uint8_t ax;
    uint8_t *row = st->buf[st->fill];
    row[0] = x;
    row[1] = y;
    row[2] = z;
    st->fill++;
    st->closed = 0;
    if (st->fill >= cfg->window) {
        close_window(st, cfg);
        st->closed = 1;
    }
    for (ax = 0; ax < FW_AXES; ax++) {
        int16_t d = (int16_t)(2 * (int16_t)row[ax] - st->zero2[ax]);
        out[ax] = round_shift8((int32_t)d * (int32_t)st->k + ((int32_t)st->off[ax] << 8));
    }
    return st->last_active;
}
