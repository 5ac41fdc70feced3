/*
 * Start-up for the Cortex-M4F target images: vector table, reset (FPU on, .data copied,
 * .bss zeroed, main), a fault handler that reports through semihosting instead of hanging,
 * semihosting calls, SysTick and the stack probe (target.h). Linker symbols: sections.ld.
 */
#include "target.h"

extern uint32_t ss_data_load[], ss_data_start[], ss_data_end[], ss_bss_start[], ss_bss_end[], ss_stack_top[];
int main(void);
void ss_target_reset(void);

/* Interrupts: an image that enables one defines ss_target_irq (target.h); unexpected ones are faults. */
void ss_target_irq(void) __attribute__((weak, alias("ss_target_fault")));
void ss_target_fault(void);

/* Initial stack pointer, reset, NMI, HardFault, MemManage, BusFault, UsageFault, SVC, PendSV,
 * SysTick, then the 96 external interrupts of an STM32F405 (the MPS2 has 32 of them). */
#define IRQ8 ss_target_irq, ss_target_irq, ss_target_irq, ss_target_irq, ss_target_irq, ss_target_irq, \
             ss_target_irq, ss_target_irq
__attribute__((section(".isr_vector"), used)) static void (*const vectors[16 + 96])(void) = {
    (void (*)(void))ss_stack_top, ss_target_reset, ss_target_fault, ss_target_fault, ss_target_fault,
    ss_target_fault, ss_target_fault, 0, 0, 0, 0, ss_target_fault, ss_target_fault, 0, ss_target_fault,
    ss_target_fault, IRQ8, IRQ8, IRQ8, IRQ8, IRQ8, IRQ8, IRQ8, IRQ8, IRQ8, IRQ8, IRQ8, IRQ8};

#ifdef SS_TARGET_NEWLIB_STDIO
void initialise_monitor_handles(void); /* librdimon: opens the semihosting stdin/stdout/stderr */
void exit(int code) __attribute__((noreturn));
/* newlib's exit runs __libc_fini_array, which calls _fini (crti.o, left out by -nostartfiles). */
void _init(void);
void _fini(void);
void _init(void) {}
void _fini(void) {}
#endif

void ss_target_reset(void) {
    uint32_t *src = ss_data_load, *dst;
    /* CP10 and CP11 (the FPU) full access before any floating-point instruction */
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
    __asm volatile("dsb\n\tisb" ::: "memory");
    for (dst = ss_data_start; dst < ss_data_end;) *dst++ = *src++;
    for (dst = ss_bss_start; dst < ss_bss_end;) *dst++ = 0;
#ifdef SS_TARGET_NEWLIB_STDIO
    initialise_monitor_handles();
    exit(main()); /* flushes stdio */
#else
    ss_target_exit(main());
#endif
}

static uint32_t semihost(uint32_t op, const void *arg) {
    register uint32_t r0 __asm("r0") = op;
    register const void *r1 __asm("r1") = arg;
    __asm volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void ss_target_print(const char *text) { (void)semihost(0x04u, text); }

void ss_target_print_uint(unsigned long value) {
    char text[24], *p = text + sizeof text - 1;
    *p = '\0';
    do {
        *--p = (char)('0' + value % 10u);
        value /= 10u;
    } while (value != 0);
    ss_target_print(p);
}

size_t ss_target_cmdline(char *buf, size_t size) {
    uint32_t block[2];
    if (size == 0) return 0;
    block[0] = (uint32_t)(uintptr_t)buf;
    block[1] = (uint32_t)size;
    if (semihost(0x15u, block) != 0u || block[1] >= size) { /* SYS_GET_CMDLINE */
        buf[0] = '\0';
        return 0;
    }
    buf[block[1]] = '\0';
    return block[1];
}

void ss_target_exit(int code) {
    const uint32_t block[2] = {0x20026u, (uint32_t)code}; /* ADP_Stopped_ApplicationExit, exit code */
    for (;;) (void)semihost(0x20u, block);                 /* SYS_EXIT_EXTENDED */
}

void ss_target_fault(void) {
    ss_target_print("target: fault (HardFault, MemManage, BusFault, UsageFault, NMI or an unexpected interrupt)\n");
    ss_target_exit(3);
}

void ss_target_systick_start(void) {
    volatile uint32_t *const st = (volatile uint32_t *)0xE000E010u;
    st[0] = 0;           /* CSR: off */
    st[1] = 0xFFFFFFu;   /* RVR */
    st[2] = 0;           /* CVR: any write clears it; it reloads on the first tick */
    st[0] = 0x5u;        /* CSR: enable, processor clock, no interrupt */
}

#define STACK_PATTERN 0x5A5AA5A5u
#define STACK_MARGIN 32u /* bytes just below the stack pointer left unpainted: the painting call's own frame */
#define STACK_WINDOW 8192u /* bytes painted at most (the deepest the probe can see) */

static uint32_t *g_stack_base, *g_stack_floor;

static uint32_t *stack_pointer(void) {
    uint32_t *sp;
    __asm volatile("mov %0, sp" : "=r"(sp));
    return sp;
}

void ss_target_stack_paint(void) {
    uint32_t *p, *top;
    g_stack_base = stack_pointer();
    top = g_stack_base - STACK_MARGIN / 4;
    g_stack_floor = g_stack_base - STACK_WINDOW / 4 > ss_bss_end ? g_stack_base - STACK_WINDOW / 4 : ss_bss_end;
    for (p = g_stack_floor; p < top; ++p) *p = STACK_PATTERN;
}

/* The lowest word that no longer holds the pattern; the unpainted margin counts as used. */
size_t ss_target_stack_used(void) {
    uint32_t *p = g_stack_floor, *top = g_stack_base - STACK_MARGIN / 4;
    while (p < top && *p == STACK_PATTERN) ++p;
    return (size_t)(g_stack_base - p) * 4u;
}
