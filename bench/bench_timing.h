/* Timing helpers shared by the C benchmarks (bench_core.c, bench_chain.c). */
#ifndef SS_BENCH_TIMING_H
#define SS_BENCH_TIMING_H

#include <time.h>

/* Keep the compiler from hoisting a loop-invariant call out of a timing loop. */
#if defined(__GNUC__) || defined(__clang__)
#define CLOBBER_MEMORY() __asm__ __volatile__("" : : : "memory")
#else
#define CLOBBER_MEMORY() ((void)0)
#endif

/* Monotonic clock, seconds. */
static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

#endif
