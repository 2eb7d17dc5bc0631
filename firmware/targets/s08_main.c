/*
 * s08_main.c: the MC9S08QG8 image whose flash and RAM are reported (make s08).
 * A representative sample loop: three ADC conversions, fw_sample, the calibrated values
 * out of the SCI. Register addresses per the MC9S08QG8 data sheet's direct-page map; the
 * loop is for sizing (clock, ADC and SCI set-up are left at their reset defaults here).
 */
#include "accel_fw.h"

#define ADCSC1 (*(volatile uint8_t *)0x0010)
#define ADCSC2 (*(volatile uint8_t *)0x0011)
#define ADCRL (*(volatile uint8_t *)0x0013)
#define SCIS1 (*(volatile uint8_t *)0x0024)
#define SCID (*(volatile uint8_t *)0x0027)


static uint8_t adc_read(uint8_t channel)
{
    ADCSC1 = channel;
    while (!(ADCSC1 & 0x80u)) {
    }
    return ADCRL;
}

static void sci_put(uint8_t b)
{
    while (!(SCIS1 & 0x80u)) {
    }
    SCID = b;
}

void main(void)
{
    static int16_t out[FW_AXES];
    static uint8_t ax, flag;
    fw_init();
    for (;;) {
        uint8_t x = adc_read(0);
        uint8_t y = adc_read(1);
        uint8_t z = adc_read(2);
        flag = fw_sample(x, y, z, out);
        sci_put(flag);
        for (ax = 0; ax < FW_AXES; ax++) {
            sci_put((uint8_t)((uint16_t)out[ax] >> 8));
            sci_put((uint8_t)(out[ax] & 0xFF));
        }
    }
}
