/*
 * accel_fw: the Gietzelt 2008 streaming self-calibration for 8-bit microcontrollers.
 *
 * Plain C99, no dynamic memory, integer arithmetic only. All mutable data lives in one
 * struct (fw_state fw); the settings are a separate struct (fw_config fw_cfg) that the
 * 8-bit image keeps in flash. See firmware/README.md for the design, the memory map and
 * the bound of the median.
 *
 * Per sample:   fw_sample(x, y, z, out)  ->  causal activity flag (0/1)
 *               out[3] = calibrated values in Q10 (1024 = one unit of the paper's a''')
 */
#ifndef ACCEL_FW_H
#define ACCEL_FW_H

#include <stdint.h>

/* Largest window the state can buffer (W samples of 3 bytes each). */
#ifndef FW_MAX_WINDOW
#define FW_MAX_WINDOW 40
#endif

#define FW_AXES 3
#ifndef FW_FINE_SHIFT
#define FW_FINE_SHIFT 5      /* coarse bins of 2^5 = 32 counts */
#endif
#define FW_FINE_BINS (1 << FW_FINE_SHIFT)            /* one value each: the median's bin */
#define FW_COARSE_BINS ((256 >> FW_FINE_SHIFT) + 1)  /* 9: the grid is shifted per axis */
#define FW_Q 10              /* output fixed point: value * 2^FW_Q */

/* Step 2's mean length follows median moves through a cluster model of the samples
 * already summed (README.md, "Mean length"): FW_CLUSTERS slots of exact sums. 0: the
 * lagged sum alone (the S08 image, which has no RAM for them). */
#ifndef FW_CLUSTERS
#define FW_CLUSTERS 8
#endif
#if FW_CLUSTERS > 8
#error "FW_CLUSTERS: at most 8 (the model's correction is summed in 32 bits)"
#endif

typedef struct {
    uint8_t window;          /* W, 2..FW_MAX_WINDOW */
    uint16_t s_num;          /* threshold s = s_num / s_den (eq. 3: passive <=> m_i/m < s) */
    uint16_t s_den;          /* s_den * W * W * 3 * 255 must fit 32 bits: s_den <= 1000 */
    uint32_t min_d16;        /* floor under m, in units of (3 W^2 counts) / 16 */
    uint16_t horizon;        /* 0: m is the plain mean of every window; H: forgetting */
    uint16_t warmup;         /* active windows learned before the map replaces the prior */
    uint16_t prior_zero2;    /* prior map: 2 x counts at 0 (e.g. 256) */
    uint32_t prior_k;        /* prior map: round(2^(FW_Q+7) / counts per unit) */
} fw_config;

#if FW_CLUSTERS > 0
/* Exact sums over the active samples assigned to one cluster (whole windows), and the
 * moments derived from them, kept until the sums change (bit-serial divisions are what
 * costs on an 8-bit core). */
typedef struct {
    uint16_t n;              /* samples */
    uint32_t sum[FW_AXES];   /* sum of a per axis (counts) */
    uint32_t sq;             /* sum of ||a - 128||^2 (counts^2) */
    uint16_t mu[FW_AXES];    /* derived: centroid, 1/64 counts */
    uint32_t v;              /* derived: mean squared spread about mu, 1/4096 counts^2 */
} fw_cluster;
#endif

/* The pipeline's defaults (PipelineConfig): W = 40, s = 1.2, floor 0.02 g at the 4 g
 * nominal 23.27 counts/g (min_d16 = 16 * 3 * 40^2 * 0.02 * 23.27), no forgetting,
 * 30 warm-up windows, prior = nominal (128 counts, 23.27 counts/g). */
#define FW_CONFIG_DEFAULT {40, 6, 5, 35747u, 0, 30, 256, 5632u}

typedef struct {
    /* -- activity detector (eq. 2-3) -- */
    uint8_t buf[FW_MAX_WINDOW][FW_AXES];  /* the window in progress */
    uint8_t fill;                          /* samples in buf */
    uint8_t last_active;                   /* verdict of the last closed window */
    uint8_t closed;                        /* 1 when the last sample closed a window */
    uint16_t n_windows;                    /* windows in the reference (saturates at H) */
    uint32_t t_sum;                        /* sum of D_i = 3 W^2 m_i over those windows */
    /* -- online median: coarse histogram + fine histogram of the median's coarse bin -- */
    uint16_t coarse[FW_AXES][FW_COARSE_BINS];
    uint16_t fine[FW_AXES][FW_FINE_BINS];
    uint16_t n_above[FW_AXES];             /* samples above the fine bin since it was set */
    uint8_t fine_bin[FW_AXES];             /* which coarse bin the fine one refines */
    uint8_t grid[FW_AXES];                 /* coarse bin = (v + FW_FINE_BINS - grid) >> shift */
    uint8_t above_min[FW_AXES];            /* smallest value above the fine bin since set */
    uint8_t exact;                         /* bit per axis: the median is exact */
    uint8_t moves;                         /* times a fine bin moved (saturates at 255) */
    int16_t med2[FW_AXES];                 /* 2 x median per axis (counts) */
    /* -- prescaling (eq. 1): L = mean ||a - m|| over the active samples -- */
    uint32_t len_sum;                      /* sum of ||a - m|| (1/16 counts): each window's
                                              lengths at the median after it, corrected at
                                              every later move by the cluster model */
    uint32_t len_n;                        /* samples in len_sum */
    uint32_t len_err;                      /* bound on |len_sum - exact sum at m| */
#if FW_CLUSTERS > 0
    fw_cluster cl[FW_CLUSTERS];            /* the model of the samples in len_sum */
    uint8_t n_cl;                          /* clusters in use */
#endif
    uint16_t active_windows;
    /* -- the applied map: out = ((2a - 2m) * k) >> 8 + off (prior: 2m = prior_zero2) -- */
    uint8_t have_map;
    int16_t off[FW_AXES];                  /* relative location, Q10 */
    uint32_t k;                            /* round(2^(FW_Q+7) / 2L), 2L in counts */
} fw_state;

/*
 * The one state and the settings, as globals: an 8-bit core addresses a global directly
 * (extended addressing), which on the HCS08 is half the code of reaching every field
 * through a pointer. FW_CONST_CONFIG (the S08 image) keeps the settings in flash.
 */
#if defined(__SDCC) && !defined(FW_STATE_STORAGE)
#define FW_STATE_STORAGE __xdata
#endif
#ifndef FW_STATE_STORAGE
#define FW_STATE_STORAGE
#endif
#ifdef FW_CONST_CONFIG
#define FW_CONFIG_STORAGE const
#define FW_CONFIG_INIT = FW_CONFIG_DEFAULT
#else
#define FW_CONFIG_STORAGE FW_STATE_STORAGE
#define FW_CONFIG_INIT
#endif
extern FW_CONFIG_STORAGE fw_config fw_cfg;
extern FW_STATE_STORAGE fw_state fw;

/* Start empty (the prior map applies); fw_cfg must be set before. */
void fw_init(void);

/* Take in one sample; write its calibrated values (Q10) and return its causal flag. */
uint8_t fw_sample(uint8_t x, uint8_t y, uint8_t z, int16_t *out);

#endif
