/*
 * link.ld - memory layout of the PIL images (docs/pil.md): flash at 0 and RAM
 * at 0x20000000, where both QEMU machines have them (microbit: nRF51822,
 * 256 KiB flash, 16 KiB RAM; mps2-an386: 4 MiB at each, of which these use
 * the same amounts, so the two images are laid out alike).
 *
 * RAM: .data, .bss, then the stack: its lowest PIL_GUARD bytes are the guard
 * (canary words, and on the M4 an MPU region), the rest is painted at reset
 * so the high-water mark can be read (startup.c).
 */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 256K
    RAM   (rw)  : ORIGIN = 0x20000000, LENGTH = 16K
}

STACK_SIZE = 4K;
PIL_GUARD = 32;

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

    /* the stack: top of RAM down to _sstack; the MPU wants the guard aligned to its size */
    _estack = ORIGIN(RAM) + LENGTH(RAM);
    _sstack = _estack - STACK_SIZE;
    _sguard = _sstack;
    _eguard = _sstack + PIL_GUARD;
    ASSERT(_ebss <= _sstack, "RAM: .data + .bss run into the stack")
    ASSERT((_sguard % PIL_GUARD) == 0, "the stack guard must be aligned to its size")
}
