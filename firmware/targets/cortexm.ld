/* Minimal Cortex-M layout for sizing; FLASH_SIZE / RAM_SIZE come from the Makefile. */
MEMORY
{
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = FLASH_SIZE
    RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = RAM_SIZE
}
_estack = ORIGIN(RAM) + LENGTH(RAM);
SECTIONS
{
    .text : { KEEP(*(.isr_vector)) *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
    _sidata = LOADADDR(.data);
    .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
    .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; } > RAM
    /DISCARD/ : { *(.ARM.exidx*) *(.comment) }
}
