/*
 * fw_host.c: batch entry point of the host build (libaccel_fw.so), used by the Python
 * tests through ctypes. It runs the same fw_sample() as the targets, sample by sample.
 */
#include <stddef.h>
#include "accel_fw.h"

/* Size of the state, so the caller can check its ctypes layout is not needed. */
size_t fw_state_size(void)
{
    return sizeof(fw_state);
}

/*
 * Run n samples (raw: n x 3 bytes). Per sample: flags[i], out[3 i + axis] (Q10).
 * Per closed window j (at most max_windows): med2[3 j + axis] after it, exact[j],
 * len16[j] = sum of lengths (1/16 counts) over lenn[j] samples, lerr16[j] its error bound,
 * window_active[j].
 * Returns the number of windows closed; *final_state receives the state.
 */
long fw_run(const fw_config *cfg, const uint8_t *raw, long n, uint8_t *flags, int16_t *out,
            int16_t *med2, uint8_t *exact, uint32_t *len16, uint32_t *lerr16,
            uint8_t *window_active, uint32_t *lenn, long max_windows,
            fw_state *final_state)
{
    long i, j = 0;
    fw_cfg = *cfg;
    fw_init();
    for (i = 0; i < n; i++) {
        const uint8_t *s = raw + 3 * i;
        flags[i] = fw_sample(s[0], s[1], s[2], out + 3 * i);
        if (fw.closed && j < max_windows) {
            uint8_t ax;
            for (ax = 0; ax < FW_AXES; ax++) {
                med2[3 * j + ax] = fw.med2[ax];
            }
            exact[j] = fw.exact;
            len16[j] = fw.len_sum;
            lerr16[j] = fw.len_err;
            lenn[j] = fw.len_n;
            window_active[j] = fw.last_active;
            j++;
        }
    }
    if (final_state) {
        *final_state = fw;
    }
    return j;
}
