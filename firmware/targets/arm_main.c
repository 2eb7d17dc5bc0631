/*
 * arm_main.c: a bare Cortex-M0+ / M4F image for sizing (make m0plus m4f): vector table,
 * reset handler (copy .data, clear .bss), and the same sample loop as the S08 image with
 * the I/O as two memory-mapped words (a stand-in for an ADC FIFO and a UART).
 */
#include <stdint.h>
#include "accel_fw.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;

#define SAMPLE_IN (*(volatile uint32_t *)0x40000000u)
#define RESULT_OUT (*(volatile uint32_t *)0x40000004u)

int main(void)
{
    int16_t out[FW_AXES];
    fw_init();
    for (;;) {
        uint32_t s = SAMPLE_IN;
        uint8_t flag = fw_sample((uint8_t)s, (uint8_t)(s >> 8), (uint8_t)(s >> 16), out);
        RESULT_OUT = ((uint32_t)flag << 16) | (uint16_t)out[0];
        RESULT_OUT = ((uint32_t)(uint16_t)out[1] << 16) | (uint16_t)out[2];
    }
}

void Reset_Handler(void)
{
    uint32_t *src = &_sidata, *dst = &_sdata;
    while (dst < &_edata) {
        *dst++ = *src++;
    }
    for (dst = &_sbss; dst < &_ebss; dst++) {
        *dst = 0;
    }
    main();
    for (;;) {
    }
}

void Default_Handler(void)
{
    for (;;) {
    }
}

__attribute__((section(".isr_vector"), used))
const void *const vectors[16] = {
    &_estack, (const void *)Reset_Handler, (const void *)Default_Handler,
    (const void *)Default_Handler,
};
