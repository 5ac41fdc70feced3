/*
 * The block pipeline (core/src/ss_pipeline.h) against the public per-step functions, and its
 * compiled variants against each other. Built twice like test_core: double and float.
 *
 *  - reference: each frame composed from ss_matrix_from_euler_deg / ss_matrix_from_quaternion,
 *    ss_matrix_multiply_transposed (mountings), ss_matrix_relative, ss_joint_from_matrix,
 *    ss_matrix_from_joint, ss_matrix_multiply and ss_euler_deg_from_matrix, as the core did
 *    before the pipeline; the pipeline must agree within 1e-12 (double) and is expected to
 *    agree exactly (the arithmetic is the same, operation for operation);
 *  - every compiled variant (portable, AVX2, AVX-512, where this CPU runs them) gives
 *    bit-identical results to the portable one, single frames and batches alike;
 *  - a batch gives bit-identical results to its frames one at a time, for robots whose
 *    sensor count does not divide the block size, equals it, or exceeds it;
 *  - inputs that hit the kernels' special cases (exact multiples of 90 deg, hence exact
 *    zeros for atan2; angles beyond 1e9 deg; gimbal lock) go through the scalar fix-ups.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "snakesense/snakesense.h"
#include "buffers.h"
#include "check.h"
#include "../src/ss_pipeline.h"

#ifdef SS_USE_FLOAT
#define AGREE 1e-4 /* deg and mm: float rounding; the pipeline is expected to match exactly anyway */
#else
#define AGREE 1e-12
#endif

/* Bitwise equality of all outputs of frames [0, frames). */
static int outputs_identical(const outputs *a, const outputs *b, size_t frames) {
    const size_t n = (size_t)a->n, bodies = n + 1;
    return memcmp(a->joint, b->joint, frames * 2 * n * sizeof(ss_real)) == 0 &&
           memcmp(a->twist, b->twist, frames * n * sizeof(ss_real)) == 0 &&
           memcmp(a->xyz, b->xyz, frames * 3 * bodies * sizeof(ss_real)) == 0 &&
           memcmp(a->matrix, b->matrix, frames * 9 * bodies * sizeof(ss_real)) == 0 &&
           memcmp(a->rpy, b->rpy, frames * 3 * bodies * sizeof(ss_real)) == 0;
}

/* Largest difference over all outputs, and how many values differ at all (== treats -0 as 0). */
static double outputs_diff(const outputs *a, const outputs *b, size_t frames, size_t *differing) {
    const size_t n = (size_t)a->n, bodies = n + 1;
    const ss_real *pa[5] = {a->joint, a->twist, a->xyz, a->matrix, a->rpy};
    const ss_real *pb[5] = {b->joint, b->twist, b->xyz, b->matrix, b->rpy};
    const size_t count[5] = {2 * n, n, 3 * bodies, 9 * bodies, 3 * bodies};
    double worst = 0;
    size_t f, i;
    *differing = 0;
    for (f = 0; f < 5; ++f)
        for (i = 0; i < frames * count[f]; ++i) {
            double d = fabs((double)pa[f][i] - (double)pb[f][i]);
            if (f == 4 && d > 359.0 && d < 361.0) d = fabs(d - 360.0); /* roll/yaw at +-180 */
            if (pa[f][i] != pb[f][i]) ++*differing;
            if (!(d <= worst)) worst = d; /* NaN counts */
        }
    return worst;
}

/* ------------------------------------------------------------------ the reference: public per-step functions */

static void reference_frame(const ss_robot *robot, ss_pipeline_input kind, const ss_real *in, const ss_shape *out) {
    const int n = robot->modules;
    ss_real world[SS_MAX_MODULES + 1][9], r[9], p[3] = {0, 0, 0}, next[9], nearest[9], rel[9], g[9];
    int i, j, k;
    for (k = 0; k < 9; ++k) r[k] = k % 4 == 0 ? 1 : 0;
    if (kind != SS_PIPELINE_JOINTS) {
        for (i = 0; i <= n; ++i) {
            ss_real m[9];
            if (kind == SS_PIPELINE_EULER) ss_matrix_from_euler_deg(in + 3 * i, m);
            else if (kind == SS_PIPELINE_QUATERNION) ss_matrix_from_quaternion(in + 4 * i, m);
            else memcpy(m, in + 9 * i, sizeof m);
            if (robot->mounted[i]) ss_matrix_multiply_transposed(m, robot->platform_from_sensor[i], world[i]);
            else memcpy(world[i], m, sizeof m);
        }
    }
    for (j = 0; j < n; ++j) {
        const ss_real d1 = robot->d1_mm[j], d2 = robot->d2_mm[j];
        if (kind == SS_PIPELINE_JOINTS) {
            ss_matrix_from_joint(robot->joint_order, in[2 * j], in[2 * j + 1], nearest);
            out->joint_deg[2 * j] = in[2 * j];
            out->joint_deg[2 * j + 1] = in[2 * j + 1];
            out->twist_deg[j] = 0;
        } else {
            ss_joint joint;
            ss_matrix_relative(world[j], world[j + 1], rel);
            ss_joint_from_matrix(robot->joint_order, rel, &joint, nearest);
            out->joint_deg[2 * j] = joint.theta_x_deg;
            out->joint_deg[2 * j + 1] = joint.theta_y_deg;
            out->twist_deg[j] = joint.twist_deg;
        }
        ss_matrix_multiply(r, nearest, next);
        for (k = 0; k < 3; ++k) p[k] += d1 * r[3 * k + 2] + d2 * next[3 * k + 2];
        memcpy(r, next, sizeof r);
        memcpy(out->xyz_mm + 3 * j, p, sizeof p);
        memcpy(out->matrix + 9 * j, r, sizeof r);
        ss_euler_deg_from_matrix(r, out->rpy_deg + 3 * j);
    }
    for (k = 0; k < 3; ++k)
        p[k] += r[3 * k] * robot->tool_xyz_mm[0] + r[3 * k + 1] * robot->tool_xyz_mm[1] + r[3 * k + 2] * robot->tool_xyz_mm[2];
    ss_matrix_multiply(r, robot->pn_from_g, g);
    memcpy(out->xyz_mm + 3 * n, p, sizeof p);
    memcpy(out->matrix + 9 * n, g, sizeof g);
    ss_euler_deg_from_matrix(g, out->rpy_deg + 3 * n);
}

/* ------------------------------------------------------------------ inputs */

static const size_t g_width[4] = {3, 4, 9, 2};

/* A random frame of `kind`; `special` mixes in multiples of 90 deg, gimbal lock and huge angles. */
static void random_frame(ss_pipeline_input kind, int n, int special, ss_real *in) {
    const int items = kind == SS_PIPELINE_JOINTS ? n : n + 1;
    int i, k;
    for (i = 0; i < items; ++i) {
        ss_real *v = in + g_width[kind] * (size_t)i;
        double a[3];
        const int pick = special ? (int)(next_u64() % 8) : 7;
        for (k = 0; k < 3; ++k) a[k] = uniform(-180, 180);
        if (pick == 0) a[0] = a[1] = a[2] = 0.0;
        if (pick == 1) a[0] = 90.0 * (double)(int)uniform(-4, 5), a[2] = 90.0 * (double)(int)uniform(-4, 5);
        if (pick == 2) a[1] = next_u64() & 1 ? 90.0 : -90.0; /* gimbal lock */
        if (pick == 3) a[2] = 1e10 + uniform(0, 1e6); /* beyond the sincos kernel */
        if (pick == 4) a[0] = 180.0, a[1] = 0.0, a[2] = -180.0;
        if (pick == 5 && i > 0 && kind != SS_PIPELINE_JOINTS) { /* same as the sensor below: a zero joint */
            memcpy(v, v - g_width[kind], g_width[kind] * sizeof(ss_real));
            continue;
        }
        switch (kind) {
        case SS_PIPELINE_EULER:
            for (k = 0; k < 3; ++k) v[k] = (ss_real)a[k];
            break;
        case SS_PIPELINE_QUATERNION: {
            double q[4], norm = 0;
            for (k = 0; k < 4; ++k) q[k] = pick < 2 ? (k == (int)(next_u64() % 4) ? 1.0 : 0.0) : uniform(-1, 1);
            for (k = 0; k < 4; ++k) norm += q[k] * q[k];
            if (norm == 0) q[0] = norm = 1;
            norm = sqrt(norm) * uniform(0.95, 1.05); /* not quite unit: normalised by the core */
            for (k = 0; k < 4; ++k) v[k] = (ss_real)(q[k] / norm);
            break;
        }
        case SS_PIPELINE_MATRIX: {
            ss_real e[3];
            for (k = 0; k < 3; ++k) e[k] = (ss_real)a[k];
            ss_matrix_from_euler_deg(e, v);
            break;
        }
        case SS_PIPELINE_JOINTS:
            v[0] = (ss_real)(pick == 3 ? 2e9 : pick < 2 ? 90.0 * (double)(int)uniform(-2, 3) : uniform(-120, 120));
            v[1] = (ss_real)uniform(-120, 120);
            break;
        }
    }
}

static void random_robot(ss_robot *robot, int n, ss_joint_order order, int mounted) {
    ss_robot_settings s = ss_robot_settings_default;
    int j, k;
    s.modules = n;
    s.joint_order = order;
    for (k = 0; k < 3; ++k) {
        s.tool_xyz_mm[k] = (ss_real)uniform(-30, 60);
        s.tool_rpy_deg[k] = (ss_real)uniform(-40, 40);
    }
    check(ss_robot_initialise(robot, &s) == SS_OK, "robot n = %d initialises", n);
    for (j = 1; j <= n; ++j) ss_robot_set_module(robot, j, (ss_real)uniform(5, 40), (ss_real)uniform(5, 40));
    if (mounted) {
        for (j = 0; j <= n; j += 2) {
            ss_real rpy[3];
            for (k = 0; k < 3; ++k) rpy[k] = (ss_real)uniform(-30, 30);
            ss_robot_set_mounting(robot, j, rpy);
        }
    }
}

/* ------------------------------------------------------------------ the checks */

static const char *const g_kind_name[4] = {"euler", "quaternion", "matrix", "joints"};
static const char *const g_variant_name[4] = {"auto", "portable", "avx2", "avx512"};

static void check_case(int n, ss_joint_order order, int mounted, ss_pipeline_input kind, size_t frames, int special) {
    ss_robot robot;
    outputs ref, one, batch, other;
    ss_real *in = xmalloc(frames * 9 * (size_t)(n + 1) * sizeof(ss_real));
    const size_t per = g_width[kind] * (size_t)(kind == SS_PIPELINE_JOINTS ? n : n + 1);
    size_t f, failed, differing;
    double worst;
    int v, ok = 1;
    char what[160];
    random_robot(&robot, n, order, mounted);
    for (f = 0; f < frames; ++f) random_frame(kind, n, special, in + f * per);
    snprintf(what, sizeof what, "n = %d, %s, %s%s, %lu frames%s", n, order == SS_JOINT_ORDER_YX ? "yx" : "xy",
             g_kind_name[kind], mounted ? ", mounted sensors" : "", (unsigned long)frames,
             special ? ", special values" : "");
    outputs_alloc(&ref, n, (int)frames);
    outputs_alloc(&one, n, (int)frames);
    outputs_alloc(&batch, n, (int)frames);
    outputs_alloc(&other, n, (int)frames);
    for (f = 0; f < frames; ++f) {
        const ss_shape rs = shape_at(&ref, (int)f), os = shape_at(&one, (int)f);
        reference_frame(&robot, kind, in + f * per, &rs);
        ok &= ss_pipeline_run(&robot, kind, 1, in + f * per, &os, NULL, SS_PIPELINE_PORTABLE) == SS_OK;
    }
    check(ok, "%s: every single frame succeeds", what);
    worst = outputs_diff(&ref, &one, frames, &differing);
    check(worst <= AGREE, "%s: pipeline vs the per-step functions: max difference %.3g (tolerance %g)", what, worst,
          AGREE);
    check(differing == 0, "%s: pipeline vs the per-step functions: %lu values differ at all (max %.3g)", what,
          (unsigned long)differing, worst);
    {
        const ss_shape bs = shape_at(&batch, 0);
        const ss_status st = ss_pipeline_run(&robot, kind, frames, in, &bs, &failed, SS_PIPELINE_PORTABLE);
        check(st == SS_OK && failed == frames, "%s: batch succeeds (status %d, failed_frame %lu)", what, (int)st,
              (unsigned long)failed);
        check(outputs_identical(&one, &batch, frames), "%s: batch bit-identical to its frames one by one", what);
    }
    for (v = SS_PIPELINE_AUTO; v <= SS_PIPELINE_AVX512; ++v) {
        const ss_shape os = shape_at(&other, 0);
        if (v == SS_PIPELINE_PORTABLE || !ss_pipeline_variant_available((ss_pipeline_variant)v)) continue;
        memset(other.joint, 0, frames * 2 * (size_t)n * sizeof(ss_real));
        check(ss_pipeline_run(&robot, kind, frames, in, &os, NULL, (ss_pipeline_variant)v) == SS_OK &&
                  outputs_identical(&batch, &other, frames),
              "%s: variant %s bit-identical to portable (batch)", what, g_variant_name[v]);
        for (f = 0; f < frames; ++f) {
            const ss_shape fs = shape_at(&other, (int)f);
            ss_pipeline_run(&robot, kind, 1, in + f * per, &fs, NULL, (ss_pipeline_variant)v);
        }
        check(outputs_identical(&batch, &other, frames), "%s: variant %s bit-identical to portable (single frames)",
              what, g_variant_name[v]);
    }
    outputs_free(&ref);
    outputs_free(&one);
    outputs_free(&batch);
    outputs_free(&other);
    free(in);
}

/* A bad frame in the middle of a batch: earlier frames complete and identical, its index reported. */
static void check_bad_frame(int n, ss_pipeline_input kind, size_t T, size_t bad) {
    ss_robot robot;
    outputs good, got;
    ss_real *in = xmalloc((size_t)T * 9 * (size_t)(n + 1) * sizeof(ss_real));
    const size_t per = g_width[kind] * (size_t)(kind == SS_PIPELINE_JOINTS ? n : n + 1);
    const size_t item = (size_t)(n / 2);
    size_t f, failed;
    ss_status st, want = SS_ERROR_NOT_FINITE;
    int v;
    random_robot(&robot, n, SS_JOINT_ORDER_YX, 0);
    for (f = 0; f < T; ++f) random_frame(kind, n, 0, in + f * per);
    outputs_alloc(&good, n, (int)T);
    outputs_alloc(&got, n, (int)T);
    {
        const ss_shape s = shape_at(&good, 0);
        ss_pipeline_run(&robot, kind, T, in, &s, NULL, SS_PIPELINE_PORTABLE);
    }
    if (kind == SS_PIPELINE_QUATERNION) {
        in[bad * per + 4 * item] *= 3; /* |q| far from 1 */
        want = SS_ERROR_NOT_UNIT;
    } else {
        in[bad * per + g_width[kind] * item + 1] = (ss_real)NAN;
    }
    for (v = SS_PIPELINE_PORTABLE; v <= SS_PIPELINE_AVX512; ++v) {
        const ss_shape s = shape_at(&got, 0);
        if (!ss_pipeline_variant_available((ss_pipeline_variant)v)) continue;
        memset(got.xyz, 0, (size_t)T * 3 * (size_t)(n + 1) * sizeof(ss_real));
        st = ss_pipeline_run(&robot, kind, T, in, &s, &failed, (ss_pipeline_variant)v);
        check(st == want && failed == bad, "n = %d, %s, %s: bad input in frame %lu: status %d (want %d), failed_frame %lu",
              n, g_kind_name[kind], g_variant_name[v], (unsigned long)bad, (int)st, (int)want, (unsigned long)failed);
        check(outputs_identical(&good, &got, bad), "n = %d, %s, %s: the %lu frames before the bad one are complete", n,
              g_kind_name[kind], g_variant_name[v], (unsigned long)bad);
    }
    outputs_free(&good);
    outputs_free(&got);
    free(in);
}

int main(void) {
    /* 1 module: many frames per block; 20: the benchmark robot; 31: n + 1 = the block size;
     * 40, 64: a frame spans blocks. */
    static const int modules[] = {1, 2, 7, 20, 31, 40, 64};
    size_t m;
    int kind, order, v;
    printf("snakesense pipeline tests, %s build; block %d items; variants:", BUILD_NAME, SS_PIPELINE_BLOCK);
    for (v = SS_PIPELINE_PORTABLE; v <= SS_PIPELINE_AVX512; ++v)
        if (ss_pipeline_variant_available((ss_pipeline_variant)v)) printf(" %s", g_variant_name[v]);
    printf(" (auto: %s)\n", g_variant_name[ss_pipeline_best_variant()]);
    for (m = 0; m < sizeof modules / sizeof modules[0]; ++m)
        for (kind = 0; kind < 4; ++kind)
            for (order = 0; order < 2; ++order) {
                check_case(modules[m], (ss_joint_order)order, 0, (ss_pipeline_input)kind, 37, 0);
                check_case(modules[m], (ss_joint_order)order, 1, (ss_pipeline_input)kind, 23, 1);
            }
    for (kind = 0; kind < 4; ++kind) {
        check_bad_frame(1, (ss_pipeline_input)kind, 40, 17);
        check_bad_frame(20, (ss_pipeline_input)kind, 40, 17);
        check_bad_frame(40, (ss_pipeline_input)kind, 40, 17);
    }
#if SS_PIPELINE_X86
    /* Batches whose outputs exceed SS_PIPELINE_STREAM_BYTES leave through non-temporal stores
     * in the x86 variants (4 MB: 2000 frames of 20 modules are 6 MB): same results. Only there:
     * these cases take 14 MB, more than the emulated microcontroller's 4 MB (docs/embedded.md). */
    for (kind = 0; kind < 4; ++kind) {
        check_case(20, SS_JOINT_ORDER_YX, kind == 1, (ss_pipeline_input)kind, 2000, kind == 2);
        check_bad_frame(20, (ss_pipeline_input)kind, 2000, 1501);
    }
#endif
    check(ss_pipeline_variant_available(SS_PIPELINE_PORTABLE) && ss_pipeline_variant_available(SS_PIPELINE_AUTO),
          "the portable variant is always there");
    check(strcmp(ss_shape_simd(), g_variant_name[ss_pipeline_best_variant()]) == 0,
          "ss_shape_simd() names the variant the pipeline picks: %s", ss_shape_simd());
    {
        ss_robot robot;
        ss_real e[6] = {0}, j[2];
        ss_shape s = {j, NULL, NULL, NULL, NULL};
        int missing = -1;
        random_robot(&robot, 1, SS_JOINT_ORDER_YX, 0);
        for (v = SS_PIPELINE_AVX2; v <= SS_PIPELINE_AVX512; ++v)
            if (!ss_pipeline_variant_available((ss_pipeline_variant)v)) missing = v;
        if (missing >= 0)
            check(ss_pipeline_run(&robot, SS_PIPELINE_EULER, 1, e, &s, NULL, (ss_pipeline_variant)missing) ==
                      SS_ERROR_ARGUMENT,
                  "a variant this CPU lacks is refused (SS_ERROR_ARGUMENT)");
        check(ss_pipeline_run(&robot, SS_PIPELINE_EULER, 1, e, &s, NULL, SS_PIPELINE_AUTO) == SS_OK,
              "optional outputs may all be NULL");
    }
    return check_summary();
}
