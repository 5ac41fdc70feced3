/*
 * Per-frame cost of the direct pipeline on the Cortex-M4F (QEMU -M netduinoplus2, an STM32F405).
 *
 * For every embedded case (testdata/ n4_yx, n10_xy, n20_yx) and frame: ss_shape_from_euler
 * between two marker calls, bench_frame_begin() and bench_frame_end(). embedded/report.py runs
 * this image twice:
 *   - with `-singlestep -d exec,nochain`: QEMU logs every executed instruction's address; the
 *     lines between leaving bench_frame_begin and entering bench_frame_end are one frame's
 *     instructions (exact), and the disassembly gives their mix for the cycle estimate;
 *   - with `-icount shift=0` (one instruction per virtual nanosecond): the SysTick ticks
 *     printed per frame (168 MHz CPU clock) give the count a second, independent way.
 * Command line (-semihosting-config arg=...): "first=F count=C" computes frames F..F+C-1 of each
 * case only (default: all), "trace" skips the stack probe (its painting would fill the trace).
 * Output, one line each, via semihosting:
 *   frame CASE INDEX TICKS STATUS
 *   case CASE MODULES FRAMES STACK_BYTES
 * Exit code 0 when every frame returned SS_OK.
 */
#include "cases.h"
#include "target.h"

__attribute__((noinline)) void bench_frame_begin(void) { __asm volatile("" ::: "memory"); }
__attribute__((noinline)) void bench_frame_end(void) { __asm volatile("" ::: "memory"); }

static ss_robot robot;
static ss_real joint_deg[SS_MAX_MODULES][2], twist_deg[SS_MAX_MODULES];
static ss_real xyz_mm[SS_MAX_MODULES + 1][3], rpy_deg[SS_MAX_MODULES + 1][3];

static void print_fields(const char *tag, const char *name, unsigned long a, unsigned long b, unsigned long c) {
    ss_target_print(tag);
    ss_target_print(" ");
    ss_target_print(name);
    ss_target_print(" ");
    ss_target_print_uint(a);
    ss_target_print(" ");
    ss_target_print_uint(b);
    ss_target_print(" ");
    ss_target_print_uint(c);
    ss_target_print("\n");
}

/* The case's robot; -1 if the core refuses it. */
static int set_up(const bench_case *c) {
    ss_robot_settings s = ss_robot_settings_default;
    int j, k;
    s.modules = c->modules;
    s.joint_order = c->joint_order;
    for (k = 0; k < 3; ++k) {
        s.tool_xyz_mm[k] = c->tool_xyz_mm[k];
        s.tool_rpy_deg[k] = c->tool_rpy_deg[k];
    }
    if (ss_robot_initialise(&robot, &s) != SS_OK) return -1;
    for (j = 0; j < c->modules; ++j) {
        if (ss_robot_set_module(&robot, j + 1, c->d1_mm[j], c->d2_mm[j]) != SS_OK) return -1;
    }
    return 0;
}

/* The number after "key=" in the command line, or `fallback`. */
static unsigned long option(const char *cmdline, const char *key, unsigned long fallback) {
    const char *p;
    for (p = cmdline; *p; ++p) {
        const char *k = key, *q = p;
        unsigned long v = 0;
        if (p != cmdline && p[-1] != ' ') continue;
        while (*k && *q == *k) ++k, ++q;
        if (*k || *q != '=' || q[1] < '0' || q[1] > '9') continue;
        for (++q; *q >= '0' && *q <= '9'; ++q) v = 10u * v + (unsigned long)(*q - '0');
        return v;
    }
    return fallback;
}

static int has_word(const char *cmdline, const char *word) {
    const char *p;
    for (p = cmdline; *p; ++p) {
        const char *w = word, *q = p;
        if (p != cmdline && p[-1] != ' ') continue;
        while (*w && *q == *w) ++w, ++q;
        if (!*w && (*q == ' ' || *q == '\0')) return 1;
    }
    return 0;
}

int main(void) {
    static char cmdline[128];
    const ss_shape out = {&joint_deg[0][0], twist_deg, &xyz_mm[0][0], NULL, &rpy_deg[0][0]};
    int i, f, failed = 0;
    size_t stack_bytes;
    unsigned long first, count;
    int probe;
    ss_target_cmdline(cmdline, sizeof cmdline);
    first = option(cmdline, "first", 0);
    count = option(cmdline, "count", 1000000ul);
    probe = !has_word(cmdline, "trace");
    ss_target_systick_start();
    for (i = 0; i < bench_case_count; ++i) {
        const bench_case *c = &bench_cases[i];
        const size_t width = 3u * (size_t)(c->modules + 1);
        if (set_up(c) != 0) {
            ss_target_print("bench: the core refused the robot of ");
            ss_target_print(c->name);
            ss_target_print("\n");
            return 1;
        }
        stack_bytes = 0;
        for (f = (int)first; f < c->frames && (unsigned long)f < first + count; ++f) {
            uint32_t t0, t1;
            ss_status st;
            if (probe) ss_target_stack_paint();
            t0 = ss_target_systick();
            bench_frame_begin();
            st = ss_shape_from_euler(&robot, c->euler_deg + (size_t)f * width, &out);
            bench_frame_end();
            t1 = ss_target_systick();
            if (probe && ss_target_stack_used() > stack_bytes) stack_bytes = ss_target_stack_used();
            failed += st != SS_OK;
            print_fields("frame", c->name, (unsigned long)f, (unsigned long)((t0 - t1) & 0xFFFFFFu), (unsigned long)st);
        }
        print_fields("case", c->name, (unsigned long)c->modules, (unsigned long)c->frames,
                     (unsigned long)stack_bytes);
    }
    return failed != 0;
}
