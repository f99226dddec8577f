/*
 * link.ld - memory layout of the Cortex-M board: 64 KiB flash at 0x08000000,
 * 8 KiB RAM at 0x20000000 (STM32L053 / small STM32F0 class).
 *
 * Flash: vector table, code, read-only data, then the initial values of
 * .data. RAM: .data, .bss, then the stack growing down from the top; the
 * ASSERT keeps at least MIN_STACK_SIZE bytes for it.
 */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 64K
    RAM   (rw)  : ORIGIN = 0x20000000, LENGTH = 8K
}

MIN_STACK_SIZE = 2K;

SECTIONS
{
    .isr_vector : ALIGN(4)
    {
        KEEP(*(.isr_vector))
    } > FLASH

    .text : ALIGN(4)
    {
        *(.text .text.*)
        *(.glue_7) *(.glue_7t) *(.vfp11_veneer) *(.v4_bx)
    } > FLASH

    .rodata : ALIGN(4)
    {
        *(.rodata .rodata.*)
    } > FLASH

    /* libgcc's 64-bit division may carry unwind tables */
    .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
    .ARM.exidx :
    {
        __exidx_start = .;
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
        __exidx_end = .;
    } > FLASH

    .data : ALIGN(4)
    {
        _sdata = .;
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT > FLASH
    _sidata = LOADADDR(.data);

    .bss (NOLOAD) : ALIGN(4)
    {
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM

    _estack = ORIGIN(RAM) + LENGTH(RAM);
    ASSERT(_ebss + MIN_STACK_SIZE <= _estack, "RAM: .data + .bss leave less than MIN_STACK_SIZE for the stack")
}
