/*
 * Per-frame latency of the chain estimator in C (ss_chain_from_euler), next to the direct
 * pipeline (ss_shape_from_euler) on the same frames, and the cost of one dense Gauss-Newton
 * solve of the same normal equations (the O(n^3) alternative to the chain recursion).
 * bench/bench_chain.py writes the frames and builds and runs this.
 *
 *     bench_chain MODULES FRAMES_FILE FRAMES REPEATS
 *
 * FRAMES_FILE: FRAMES x (MODULES+1) x 3 float64 WT901 Euler angles (degrees), a smooth noisy
 * recording, run in order (warm start) once per repeat. Robot: d1 = d2 = 25 mm, order yx,
 * tool (0, 0, 40) mm. Prints per repeat "chain_ns_per_frame", "direct_ns_per_frame",
 * "dense_ns_per_iteration", then "iterations_mean" and "g_xyz_mm x y z" of the last frame.
 */
#define _POSIX_C_SOURCE 199309L

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "snakesense/snakesense.h"
#include "bench_timing.h"


#define NMAX SS_MAX_MODULES
#define ROWS (3 * (NMAX + 1))
#define COLS (2 * NMAX + 3)


static ss_chain g_chain;
static double g_jac[ROWS * COLS], g_res[ROWS], g_h[COLS * COLS], g_b[COLS];

/* One Gauss-Newton step of the chain's least squares solved densely: H = J^T J, Cholesky. */
static double dense_step(const ss_chain *chain, const double *world_from_platform, const double *base,
                         const double *joint, int n) {
    const int rows = 3 * (n + 1), cols = 2 * n + 3;
    int i, j, k;
    ss_chain_residuals(chain, world_from_platform, base, joint, g_res, g_jac);
    for (i = 0; i < cols; ++i) {
        double g = 0;
        for (k = 0; k < rows; ++k) g += g_jac[k * cols + i] * g_res[k];
        g_b[i] = -g;
        for (j = 0; j <= i; ++j) {
            double v = 0;
            for (k = 0; k < rows; ++k) v += g_jac[k * cols + i] * g_jac[k * cols + j];
            g_h[i * cols + j] = v + (i == j ? 1e-9 : 0.0);
        }
    }
    for (j = 0; j < cols; ++j) { /* in-place Cholesky, lower triangle */
        double d = g_h[j * cols + j];
        for (k = 0; k < j; ++k) d -= g_h[j * cols + k] * g_h[j * cols + k];
        d = d > 0 ? sqrt(d) : 1.0;
        g_h[j * cols + j] = d;
        for (i = j + 1; i < cols; ++i) {
            double v = g_h[i * cols + j];
            for (k = 0; k < j; ++k) v -= g_h[i * cols + k] * g_h[j * cols + k];
            g_h[i * cols + j] = v / d;
        }
    }
    for (i = 0; i < cols; ++i) { /* forward and back substitution */
        double v = g_b[i];
        for (k = 0; k < i; ++k) v -= g_h[i * cols + k] * g_b[k];
        g_b[i] = v / g_h[i * cols + i];
    }
    for (i = cols - 1; i >= 0; --i) {
        double v = g_b[i];
        for (k = i + 1; k < cols; ++k) v -= g_h[k * cols + i] * g_b[k];
        g_b[i] = v / g_h[i * cols + i];
    }
    return g_b[0];
}

int main(int argc, char **argv) {
    static double joint[NMAX][2], xyz[NMAX + 1][3], matrix[NMAX + 1][9], rpy[NMAX + 1][3], twist[NMAX];
    static double platforms[(NMAX + 1) * 9];
    ss_robot robot;
    ss_robot_settings settings = ss_robot_settings_default;
    ss_chain_settings chain_settings = ss_chain_settings_default;
    ss_chain_health health;
    ss_shape shape;
    double *frames_deg, sink = 0;
    long frames, f, iterations_total = 0;
    int modules, repeats, r, i;
    FILE *file;

    if (argc != 5) {
        fprintf(stderr, "usage: %s MODULES FRAMES_FILE FRAMES REPEATS\n", argv[0]);
        return 2;
    }
    modules = atoi(argv[1]);
    frames = atol(argv[3]);
    repeats = atoi(argv[4]);
    if (modules < 1 || modules > NMAX || frames < 1 || repeats < 1) {
        fprintf(stderr, "bench_chain: MODULES must be 1..%d, FRAMES and REPEATS >= 1\n", NMAX);
        return 2;
    }
    frames_deg = malloc(sizeof(double) * (size_t)frames * (size_t)(modules + 1) * 3);
    file = fopen(argv[2], "rb");
    if (frames_deg == NULL || file == NULL ||
        fread(frames_deg, sizeof(double) * (size_t)(modules + 1) * 3, (size_t)frames, file) != (size_t)frames) {
        fprintf(stderr, "bench_chain: cannot read %ld frames of %d sensors from %s\n", frames, modules + 1, argv[2]);
        return 2;
    }
    fclose(file);
    settings.modules = modules;
    settings.tool_xyz_mm[2] = 40.0;
    ss_robot_initialise(&robot, &settings);
    ss_chain_initialise(&g_chain, &robot, &chain_settings);
    shape.joint_deg = &joint[0][0];
    shape.twist_deg = twist;
    shape.xyz_mm = &xyz[0][0];
    shape.matrix = &matrix[0][0];
    shape.rpy_deg = &rpy[0][0];

    for (r = 0; r < repeats; ++r) {
        double start, chain_s, direct_s, dense_s;
        long dense_count = 0;
        ss_chain_reset(&g_chain);
        iterations_total = 0;
        start = now_s();
        for (f = 0; f < frames; ++f) {
            if (ss_chain_from_euler(&g_chain, frames_deg + f * (modules + 1) * 3, &shape, &health) != SS_OK) {
                fprintf(stderr, "bench_chain: frame %ld failed\n", f);
                return 1;
            }
            iterations_total += health.iterations;
            CLOBBER_MEMORY();
        }
        chain_s = now_s() - start;
        start = now_s();
        for (f = 0; f < frames; ++f) {
            ss_shape_from_euler(&robot, frames_deg + f * (modules + 1) * 3, &shape);
            CLOBBER_MEMORY();
        }
        direct_s = now_s() - start;
        for (i = 0; i <= modules; ++i) /* the dense solve on the last frame's sensors, from the fit */
            ss_matrix_from_euler_deg(frames_deg + ((frames - 1) * (modules + 1) + i) * 3, platforms + 9 * i);
        start = now_s();
        do {
            sink += dense_step(&g_chain, platforms, g_chain.world_from_p0, &g_chain.joint_deg[0][0], modules);
            ++dense_count;
            CLOBBER_MEMORY();
        } while (now_s() - start < 0.05);
        dense_s = now_s() - start;
        printf("chain_ns_per_frame %.3f\n", 1e9 * chain_s / (double)frames);
        printf("direct_ns_per_frame %.3f\n", 1e9 * direct_s / (double)frames);
        printf("dense_ns_per_iteration %.3f\n", 1e9 * dense_s / (double)dense_count);
    }
    ss_chain_reset(&g_chain);
    for (f = 0; f < frames; ++f) ss_chain_from_euler(&g_chain, frames_deg + f * (modules + 1) * 3, &shape, NULL);
    printf("iterations_mean %.4f\n", (double)iterations_total / (double)frames);
    printf("g_xyz_mm %.17g %.17g %.17g\n", xyz[modules][0], xyz[modules][1], xyz[modules][2]);
    if (sink == 12345.678) printf("(sink)\n");
    free(frames_deg);
    return 0;
}
