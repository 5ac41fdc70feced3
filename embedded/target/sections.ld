/*
 * Sections shared by the target images (included by stm32f405.ld and mps2-an386.ld, which
 * define the FLASH and RAM regions). Code and constants in FLASH, .data copied to RAM by
 * startup.c, .bss zeroed; the stack starts at the top of RAM and grows down towards the end
 * of .bss (the heap, only in the test images, grows up from `end`).
 */
ENTRY(ss_target_reset)

SECTIONS
{
    .isr_vector : { KEEP(*(.isr_vector)) } > FLASH

    .text : {
        *(.text .text.*)
        *(.rodata .rodata.*)
        KEEP(*(.init)) KEEP(*(.fini))
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

    .init_array : {
        PROVIDE_HIDDEN(__init_array_start = .);
        KEEP(*(SORT(.init_array.*))) KEEP(*(.init_array))
        PROVIDE_HIDDEN(__init_array_end = .);
    } > FLASH
    .fini_array : { KEEP(*(.fini_array*)) } > FLASH
    PROVIDE_HIDDEN(__preinit_array_start = .);
    PROVIDE_HIDDEN(__preinit_array_end = .);

    . = ALIGN(4);
    ss_data_load = .;
    .data : AT(ss_data_load) {
        ss_data_start = .;
        *(.data .data.*)
        . = ALIGN(4);
        ss_data_end = .;
    } > RAM

    .bss (NOLOAD) : {
        ss_bss_start = .;
        *(.bss .bss.*) *(COMMON)
        . = ALIGN(8);
        ss_bss_end = .;
    } > RAM

    end = .;
    PROVIDE(_end = .);
    ss_stack_top = ORIGIN(RAM) + LENGTH(RAM);
}
