/*
 * sim_main.c: the test-vector harness inside uCsim's HCS08 simulator (shc08).
 * Bytes come and go through the simulator interface (simif) at SIF_ADDR, an address
 * outside the MC9S08QG8's memory map. The runner (tools/sim_run.py) breaks on
 * mark_begin / mark_end to count the cycles of each fw_sample call, and reads the stack
 * paint after the run for the deepest stack.
 */
#include "accel_fw.h"

#define SIF_ADDR 0x1800
#define SIF (*(volatile uint8_t *)SIF_ADDR)
#define PAINT 0xA5u

static uint8_t io_get(void)
{
    SIF = 'r';
    return SIF;
}

static void io_put(uint8_t b)
{
    SIF = 'w';
    SIF = b;
}

#include "fw_io.h"

volatile uint8_t sink;

void mark_begin(void)
{
    sink = 1;
}

void mark_end(void)
{
    sink = 2;
}

void main(void)
{
    static uint32_t n;
    static int16_t out[FW_AXES];
    static uint8_t x, y, z, flag;
    static volatile uint8_t __xdata *p;
    /* paint the free RAM between the data and the stack (the harness runs shallow here) */
    for (p = (volatile uint8_t __xdata *)PAINT_LO; p < (volatile uint8_t __xdata *)PAINT_HI;
         p++) {
        *p = PAINT;
    }
    io_read_config(&fw_cfg);
    fw_init();
    n = io_get32();
    /* calibration pair: the cycles of the marks alone */
    mark_begin();
    mark_end();
    while (n--) {
        x = io_get();
        y = io_get();
        z = io_get();
        mark_begin();
        flag = fw_sample(x, y, z, out);
        mark_end();
        io_write_result(&fw, flag, out);
    }
    SIF = 's';
    for (;;) {
    }
}
