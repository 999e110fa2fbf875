/* Linker script for QEMU's mps3-an547 (Cortex-M55). QEMU models ITCM at 0x0 (512 KB),
 * DTCM at 0x20000000 (512 KB) and DDR at 0x60000000; the model's weights and arenas are
 * large, so everything but the vectors, code and stack goes to DDR. The arenas keep the
 * sizes the plan gives; only their base addresses differ from the STM32N6.
 * FLASH is the board's QSPI window at 0x28000000, a ROM in QEMU (writes are ignored): the load
 * address of weights built with --weights-in-sram, which NAME_init() copies to their run address
 * in DDR: such a BUILD links a second script, gd_sections.ld (SECTIONS { INCLUDE NAME_sections.ld }). */
MEMORY
{
    ITCM  (rx)  : ORIGIN = 0x00000000, LENGTH = 512K
    FLASH (rx)  : ORIGIN = 0x28000000, LENGTH = 8M
    DTCM  (rw)  : ORIGIN = 0x20000000, LENGTH = 512K
    DDR   (rwx) : ORIGIN = 0x60000000, LENGTH = 256M
}
REGION_ALIAS("GD_WEIGHTS_RUN", DDR);
REGION_ALIAS("GD_WEIGHTS_LOAD", FLASH);

ENTRY(reset_handler)

SECTIONS
{
    .text : {
        KEEP(*(.vectors))
        *(.text*)
    } > ITCM
    /* Unwind tables stay next to the code: their PREL31 offsets reach only +-1 GiB. */
    .ARM.exidx : {
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    } > ITCM
    .rodata : {
        . = ALIGN(16);
        *(.rodata*)
        *(.gd_weights*)
        . = ALIGN(16);
    } > DDR
    .data : {
        . = ALIGN(4);
        __data_start__ = .;
        *(.data*)
        . = ALIGN(4);
        __data_end__ = .;
    } > DDR
    __data_load__ = LOADADDR(.data);
    .bss (NOLOAD) : {
        . = ALIGN(16);
        __bss_start__ = .;
        *(.bss*)
        *(COMMON)
        *(.gd_arena*)
        . = ALIGN(16);
        __bss_end__ = .;
    } > DDR
    __stack_top__ = ORIGIN(DTCM) + LENGTH(DTCM);
}
