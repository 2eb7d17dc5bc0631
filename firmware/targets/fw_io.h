/*
 * fw_io.h: the byte stream shared by the uCsim harness (sim_main.c) and the host runner
 * (host/fw_bench.c), so that their outputs can be compared byte for byte.
 *
 * Input:  fw_config as 19 little-endian bytes (window, s_num, s_den, min_d16, horizon,
 *         warmup, prior_zero2, prior_k), n (uint32), then n samples of 3 bytes.
 * Output: per sample: flag, out[3] (int16 LE); when it closed a window also med2[3]
 *         (int16 LE), exact, len_sum (uint32 LE), len_n (uint32 LE), len_err (uint32 LE);
 *         built with -DFW_IO_DEBUG, also n_cl and every cluster (n, sum[3], sq, mu[3], v), to find
 *         where a simulator run and the host first part.
 */
#ifndef FW_IO_H
#define FW_IO_H

#include "accel_fw.h"

/* Read one byte / write one byte: supplied by each runner. */
static uint8_t io_get(void);
static void io_put(uint8_t b);

static uint16_t io_get16(void)
{
    uint16_t lo = io_get();
    return (uint16_t)(lo | ((uint16_t)io_get() << 8));
}

static uint32_t io_get32(void)
{
    uint32_t lo = io_get16();
    return lo | ((uint32_t)io_get16() << 16);
}

static void io_put16(uint16_t v)
{
    io_put((uint8_t)(v & 0xFFu));
    io_put((uint8_t)(v >> 8));
}

static void io_put32(uint32_t v)
{
    io_put16((uint16_t)(v & 0xFFFFu));
    io_put16((uint16_t)(v >> 16));
}

static void io_read_config(FW_CONFIG_STORAGE fw_config *cfg)
{
    cfg->window = io_get();
    cfg->s_num = io_get16();
    cfg->s_den = io_get16();
    cfg->min_d16 = io_get32();
    cfg->horizon = io_get16();
    cfg->warmup = io_get16();
    cfg->prior_zero2 = io_get16();
    cfg->prior_k = io_get32();
}

static void io_write_result(const FW_STATE_STORAGE fw_state *st, uint8_t flag, const int16_t *out)
{
    uint8_t ax;
    io_put(flag);
    for (ax = 0; ax < FW_AXES; ax++) {
        io_put16((uint16_t)out[ax]);
    }
    if (st->closed) {
        for (ax = 0; ax < FW_AXES; ax++) {
            io_put16((uint16_t)st->med2[ax]);
        }
        io_put(st->exact);
        io_put32(st->len_sum);
        io_put32(st->len_n);
        io_put32(st->len_err);
#if defined(FW_IO_DEBUG) && FW_CLUSTERS > 0
        {
            uint8_t c;
            io_put(st->n_cl);
            for (c = 0; c < FW_CLUSTERS; c++) {
                io_put16(st->cl[c].n);
                for (ax = 0; ax < FW_AXES; ax++) {
                    io_put32(st->cl[c].sum[ax]);
                }
                io_put32(st->cl[c].sq);
                for (ax = 0; ax < FW_AXES; ax++) {
                    io_put16(st->cl[c].mu[ax]);
                }
                io_put32(st->cl[c].v);
            }
        }
#endif
    }
}

#endif
