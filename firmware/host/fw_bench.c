/*
 * fw_bench.c: host runner of the byte stream in targets/fw_io.h (stdin -> stdout).
 * Used to check the uCsim run byte for byte and as the callgrind target.
 * With -q it writes nothing (callgrind counts only the processing).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "accel_fw.h"

static int quiet;

static uint8_t io_get(void)
{
    int c = getchar();
    if (c == EOF) {
        fprintf(stderr, "fw_bench: input ended early\n");
        exit(2);
    }
    return (uint8_t)c;
}

static void io_put(uint8_t b)
{
    if (!quiet) {
        putchar(b);
    }
}

#include "../targets/fw_io.h"

int main(int argc, char **argv)
{
    int16_t out[FW_AXES];
    uint32_t n;
    quiet = (argc > 1 && strcmp(argv[1], "-q") == 0);
    io_read_config(&fw_cfg);
    fw_init();
    n = io_get32();
    while (n--) {
        uint8_t x = io_get();
        uint8_t y = io_get();
        uint8_t z = io_get();
        uint8_t flag = fw_sample(x, y, z, out);
        io_write_result(&fw, flag, out);
    }
    return 0;
}
