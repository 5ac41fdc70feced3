/*
 * Per-frame cost of the estimators on the Cortex-M4F (QEMU -M netduinoplus2, an STM32F405).
 *
 * Direct pipeline: for every embedded case (testdata/ n4_yx, n10_xy, n20_yx) and frame,
 * ss_shape_from_euler between two marker calls, bench_frame_begin() and bench_frame_end().
 * Chain estimator (only when the core has one, core/src/ss_chain.c: SS_HAVE_CHAIN): it warm-starts
 * from the previous frame, and consecutive testdata frames are unrelated poses, so it runs on a
 * smooth motion instead, made here for each case's robot: every joint axis a sine of 30 deg
 * (0.1..0.4 Hz), the base turning slowly, SMOOTH_FRAMES frames at 100 Hz, the sensors' Euler
 * angles from the core's own forward kinematics (a cost benchmark: the accuracy is tested
 * elsewhere); ss_chain_from_euler on them in order, from a cold start.
 *
 * embedded/report.py runs this image twice:
 *   - with `-icount shift=0` (one instruction per virtual nanosecond): the SysTick ticks printed
 *     per frame (168 MHz CPU clock) count the instructions of every frame;
 *   - with `-singlestep -d exec,nochain`: QEMU logs every executed instruction's address; the
 *     lines between leaving bench_frame_begin and entering bench_frame_end are one frame's
 *     instructions (exact), and the disassembly gives their mix for the cycle estimate.
 * Command line (-semihosting-config arg=...): "first=F count=C" runs frames F..F+C-1 of each case
 * only (default: all); "chain_first=F chain_count=C" the same for the chain (default: as for the
 * direct pipeline; chain_count=0: no chain) and "chain_modules=N" only for robots of at most N
 * modules; "trace" skips the stack probe (its painting would fill the trace). Only the smooth
 * frames up to the last one run are made: under the execution log every instruction counts.
 * Output, one line each, via semihosting:
 *   frame ESTIMATOR CASE INDEX TICKS STATUS ITERATIONS   (direct: case = the testdata case, 0 iterations;
 *                                                         chain: case = smooth_ + the case)
 *   case CASE MODULES FRAMES STACK_BYTES                 (the deepest stack of either estimator)
 *   chain_state BYTES                                    (sizeof(ss_chain) + sizeof(ss_chain_health), with a chain)
 * Exit code 0 when every frame returned SS_OK.
 */
#include "cases.h"
#include "target.h"

#ifdef SS_HAVE_CHAIN
#include "snakesense/ss_chain.h"
#define SMOOTH_FRAMES 50
#define SMOOTH_MAX_MODULES 20
static ss_chain g_chain;
static ss_chain_health g_health;
/* [SMOOTH_FRAMES][n+1][3] for the case's n: frames packed as run_frames reads them */
static ss_real g_smooth_euler_deg[SMOOTH_FRAMES * (SMOOTH_MAX_MODULES + 1) * 3];
#endif

__attribute__((noinline)) void bench_frame_begin(void) { __asm volatile("" ::: "memory"); }
__attribute__((noinline)) void bench_frame_end(void) { __asm volatile("" ::: "memory"); }

static ss_robot g_robot;
static ss_real g_joint_deg[SS_MAX_MODULES][2], g_twist_deg[SS_MAX_MODULES];
static ss_real g_xyz_mm[SS_MAX_MODULES + 1][3], g_rpy_deg[SS_MAX_MODULES + 1][3];

static void print_fields(const char *tag, const char *prefix, const char *name, const unsigned long *values,
                         int count) {
    int k;
    ss_target_print(tag);
    ss_target_print(" ");
    ss_target_print(prefix);
    ss_target_print(name);
    for (k = 0; k < count; ++k) {
        ss_target_print(" ");
        ss_target_print_uint(values[k]);
    }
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
    if (ss_robot_initialise(&g_robot, &s) != SS_OK) return -1;
    for (j = 0; j < c->modules; ++j) {
        if (ss_robot_set_module(&g_robot, j + 1, c->d1_mm[j], c->d2_mm[j]) != SS_OK) return -1;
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

typedef enum { DIRECT, CHAIN } estimator;

typedef struct {
    unsigned long first, count; /* frames first..first+count-1 */
    int probe;                  /* measure the stack */
    size_t stack_bytes;         /* deepest so far */
} run_options;

/* Frames [frames][width] of one case through one estimator; returns the number that failed. */
static int run_frames(estimator e, const char *name, const ss_real *frames, int count, size_t width,
                      run_options *o) {
    const ss_shape out = {&g_joint_deg[0][0], g_twist_deg, &g_xyz_mm[0][0], NULL, &g_rpy_deg[0][0]};
    int f, failed = 0;
    for (f = (int)o->first; f < count && (unsigned long)f < o->first + o->count; ++f) {
        const ss_real *in = frames + (size_t)f * width;
        unsigned long values[4];
        uint32_t t0, t1;
        ss_status st;
        int iterations = 0;
        if (o->probe) ss_target_stack_paint();
        t0 = ss_target_systick();
        bench_frame_begin();
#ifdef SS_HAVE_CHAIN
        st = e == CHAIN ? ss_chain_from_euler(&g_chain, in, &out, &g_health) : ss_shape_from_euler(&g_robot, in, &out);
        if (e == CHAIN) iterations = g_health.iterations;
#else
        st = ss_shape_from_euler(&g_robot, in, &out);
#endif
        bench_frame_end();
        t1 = ss_target_systick();
        if (o->probe && ss_target_stack_used() > o->stack_bytes) o->stack_bytes = ss_target_stack_used();
        failed += st != SS_OK;
        values[0] = (unsigned long)f;
        values[1] = (unsigned long)((t0 - t1) & 0xFFFFFFu);
        values[2] = (unsigned long)st;
        values[3] = (unsigned long)iterations;
        print_fields("frame", e == CHAIN ? "chain smooth_" : "direct ", name, values, 4);
    }
    return failed;
}

#ifdef SS_HAVE_CHAIN
/* sin of an angle in degrees through the core (Rz(deg)[1][0]), so that the bench calls no libm of its own */
static ss_real sin_deg(ss_real deg) {
    const ss_real rpy[3] = {0, 0, deg};
    ss_real m[9];
    ss_matrix_from_euler_deg(rpy, m);
    return m[3];
}

/* Frames 0..frames-1 of g_smooth_euler_deg: the smooth motion of the robot set up (see the top of the file). */
static int make_smooth_motion(int n, int frames) {
    static ss_real joint[SMOOTH_MAX_MODULES][2], matrix[SMOOTH_MAX_MODULES + 1][9];
    const ss_shape out = {&joint[0][0], NULL, NULL, &matrix[0][0], NULL};
    int f, j, a, k;
    for (f = 0; f < frames && f < SMOOTH_FRAMES; ++f) {
        const ss_real t_s = (ss_real)f / (ss_real)100;
        ss_real base_rpy[3], base[9];
        ss_real *euler = g_smooth_euler_deg + (size_t)f * 3u * (size_t)(n + 1);
        for (j = 0; j < n; ++j)
            for (a = 0; a < 2; ++a) { /* 30 deg at 0.1..0.4 Hz, a phase of its own per axis */
                const int axis = 2 * j + a;
                const ss_real hz = (ss_real)0.1 + (ss_real)0.03 * (ss_real)((axis * 7) % 11);
                joint[j][a] = (ss_real)30 * sin_deg((ss_real)360 * hz * t_s + (ss_real)(37 * axis));
            }
        if (ss_forward(&g_robot, &joint[0][0], &out) != SS_OK) return -1;
        base_rpy[0] = (ss_real)5;
        base_rpy[1] = (ss_real)-10;
        base_rpy[2] = (ss_real)30 + (ss_real)20 * t_s;
        ss_matrix_from_euler_deg(base_rpy, base);
        for (k = 0; k < 3; ++k) euler[k] = base_rpy[k];
        for (j = 0; j < n; ++j) { /* platforms P1..Pn: world_from_Pj = world_from_P0 * p0_from_Pj */
            ss_real world[9];
            ss_matrix_multiply(base, matrix[j], world);
            ss_euler_deg_from_matrix(world, &euler[3 * (j + 1)]);
        }
    }
    return 0;
}
#endif

int main(void) {
    static char cmdline[160];
    int i, failed = 0;
    run_options o;
    ss_target_cmdline(cmdline, sizeof cmdline);
    o.first = option(cmdline, "first", 0);
    o.count = option(cmdline, "count", 1000000ul);
    o.probe = !has_word(cmdline, "trace");
    ss_target_systick_start();
#ifdef SS_HAVE_CHAIN
    ss_target_print("chain_state ");
    ss_target_print_uint((unsigned long)(sizeof g_chain + sizeof g_health));
    ss_target_print("\n");
#endif
    for (i = 0; i < bench_case_count; ++i) {
        const bench_case *c = &bench_cases[i];
        unsigned long values[3];
        o.stack_bytes = 0;
        if (set_up(c) != 0) {
            ss_target_print("bench: the core refused the robot of ");
            ss_target_print(c->name);
            ss_target_print("\n");
            return 1;
        }
        failed += run_frames(DIRECT, c->name, c->euler_deg, c->frames, 3u * (size_t)(c->modules + 1), &o);
#ifdef SS_HAVE_CHAIN
        run_options chain_options = o;
        chain_options.first = option(cmdline, "chain_first", o.first);
        chain_options.count = option(cmdline, "chain_count", o.count);
        if (chain_options.count > 0 && (unsigned long)c->modules <= option(cmdline, "chain_modules", SMOOTH_MAX_MODULES)) {
            const unsigned long last = chain_options.first + chain_options.count;
            if (c->modules > SMOOTH_MAX_MODULES ||
                make_smooth_motion(c->modules, last < SMOOTH_FRAMES ? (int)last : SMOOTH_FRAMES) != 0 ||
                ss_chain_initialise(&g_chain, &g_robot, &ss_chain_settings_default) != SS_OK) {
                ss_target_print("bench: cannot set up the chain estimator for ");
                ss_target_print(c->name);
                ss_target_print("\n");
                return 1;
            }
            failed += run_frames(CHAIN, c->name, g_smooth_euler_deg, SMOOTH_FRAMES,
                                 3u * (size_t)(c->modules + 1), &chain_options);
            o.stack_bytes = chain_options.stack_bytes;
        }
#endif
        values[0] = (unsigned long)c->modules;
        values[1] = (unsigned long)c->frames;
        values[2] = (unsigned long)o.stack_bytes;
        print_fields("case", "", c->name, values, 3);
    }
    return failed != 0;
}
