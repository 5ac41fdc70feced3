/*
 * What the target images share: start-up (startup.c), ARM semihosting (the debugger's, here
 * QEMU's, console and exit code), the SysTick counter and the stack probe. Cortex-M4F only.
 * Nothing here is used by the core: it is the test and firmware harness around it.
 */
#ifndef SS_TARGET_H
#define SS_TARGET_H

#include <stddef.h>
#include <stdint.h>

/* ---- semihosting (ARM "Semihosting for AArch32 and AArch64", BKPT 0xAB on M-profile) ---- */

/** Print a NUL-terminated string on the host's console (SYS_WRITE0). */
void ss_target_print(const char *text);

/** Print an unsigned number in decimal (no stdio in the images that use this). */
void ss_target_print_uint(unsigned long value);

/**
 * The program's command line (SYS_GET_CMDLINE: QEMU's -semihosting-config arg=... values, or the
 * -kernel file name and -append), NUL-terminated. @return its length, or 0 when there is none.
 */
size_t ss_target_cmdline(char *buf, size_t size);

/** End the program: QEMU exits with `code` (SYS_EXIT_EXTENDED, reason ADP_Stopped_ApplicationExit). */
void ss_target_exit(int code) __attribute__((noreturn));

/* ---- interrupts ---- */

/**
 * Every external interrupt's handler (the vector table has one entry for all 96 of an
 * STM32F405). Weak: without a definition an interrupt is reported as a fault and ends the
 * program. An image that enables one interrupt defines this function.
 */
void ss_target_irq(void);

/* ---- SysTick: the core's 24-bit down-counter, clocked by the CPU clock ---- */

/** Start SysTick free-running from 0xFFFFFF on the processor clock, no interrupt. */
void ss_target_systick_start(void);

/** Current SysTick value (counts down; elapsed = (start - now) & 0xFFFFFF). */
static inline uint32_t ss_target_systick(void) { return *(volatile uint32_t *)0xE000E018u; }

/* ---- stack probe: fill the free RAM below the stack pointer, later find how deep it was used ---- */

/** Fill the 8 KB below (a little below) the current stack pointer with a pattern (less if .bss is nearer). */
void ss_target_stack_paint(void);

/** Bytes of stack used since then below the stack pointer ss_target_stack_paint saw (at least STACK_MARGIN, 32). */
size_t ss_target_stack_used(void);

#endif /* SS_TARGET_H */
