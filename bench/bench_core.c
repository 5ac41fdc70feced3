/*
 * Per-frame latency of the C core's whole pipeline, ss_shape_from_euler: n+1 sensor
 * Euler angles -> joint angles, twists and every pose (positions, matrices, ZYX angles),
 * the same work as robot.shape(e, out=out) in Python. bench/run.py builds and runs this.
 *
 *     bench_core MODULES ITERATIONS REPEATS [FRAMES [VARIANT]]
 *
 * FRAMES > 1 times ss_shape_from_euler_batch over FRAMES copies of the frame instead (ns per
 * frame). VARIANT (auto, portable, avx2, avx512) picks the core's compiled pipeline variant;
 * only when built with -DSS_BENCH_VARIANTS against a core that has them (core/src/ss_pipeline.h).
 *
 * Robot: MODULES modules, d1 = d2 = 25 mm, order yx, tool (0, 0, 40) mm, as in bench/run.py.
 * Input: one fixed frame of sensor angles (the one bench/run.py times in Python).
 * Prints one line per repeat, "ns_per_frame <value>", then "g_xyz_mm <x> <y> <z>" of the frame
 * (bench/run.py checks it against Python's result for the same frame).
 */
#define _POSIX_C_SOURCE 199309L

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "snakesense/snakesense.h"
#include "bench_timing.h"
#ifdef SS_BENCH_VARIANTS
#include "../core/src/ss_pipeline.h"
#endif

#ifdef SS_BENCH_VARIANTS
static ss_pipeline_variant g_variant = SS_PIPELINE_AUTO;
#endif

static ss_status run(const ss_robot *robot, long frames, const double *euler_deg, const ss_shape *shape) {
#ifdef SS_BENCH_VARIANTS
    return ss_pipeline_run(robot, SS_PIPELINE_EULER, (size_t)frames, euler_deg, shape, NULL, g_variant);
#else
    return frames == 1 ? ss_shape_from_euler(robot, euler_deg, shape)
                       : ss_shape_from_euler_batch(robot, (size_t)frames, euler_deg, shape, NULL);
#endif
}

int main(int argc, char **argv) {
    static double frame_deg[SS_MAX_MODULES + 1][3];
    double *euler_deg, *joint, *twist, *xyz, *matrix, *rpy;
    long frames = 1, f;
    ss_robot robot;
    ss_robot_settings settings = ss_robot_settings_default;
    ss_shape shape;
    long iterations, k;
    int modules, repeats, r, i;

    if (argc < 4 || argc > 6) {
        fprintf(stderr, "usage: %s MODULES ITERATIONS REPEATS [FRAMES [VARIANT]]\n", argv[0]);
        return 2;
    }
    if (argc >= 5) frames = atol(argv[4]);
    if (argc == 6) {
#ifdef SS_BENCH_VARIANTS
        static const char *const names[] = {"auto", "portable", "avx2", "avx512"};
        int v;
        for (v = 0; v < 4 && strcmp(argv[5], names[v]) != 0; ++v) {
        }
        if (v == 4 || !ss_pipeline_variant_available((ss_pipeline_variant)v)) {
            fprintf(stderr, "bench_core: variant %s is not available here\n", argv[5]);
            return 2;
        }
        g_variant = (ss_pipeline_variant)v;
#else
        fprintf(stderr, "bench_core: built without -DSS_BENCH_VARIANTS\n");
        return 2;
#endif
    }
    modules = atoi(argv[1]);
    iterations = atol(argv[2]);
    repeats = atoi(argv[3]);
    if (modules < 1 || modules > SS_MAX_MODULES || iterations < 1 || repeats < 1 || frames < 1) {
        fprintf(stderr, "bench_core: MODULES must be 1..%d, ITERATIONS, REPEATS and FRAMES >= 1\n", SS_MAX_MODULES);
        return 2;
    }
    euler_deg = malloc(sizeof(double) * (size_t)frames * 3 * (size_t)(modules + 1));
    joint = malloc(sizeof(double) * (size_t)frames * 2 * (size_t)modules);
    twist = malloc(sizeof(double) * (size_t)frames * (size_t)modules);
    xyz = malloc(sizeof(double) * (size_t)frames * 3 * (size_t)(modules + 1));
    matrix = malloc(sizeof(double) * (size_t)frames * 9 * (size_t)(modules + 1));
    rpy = malloc(sizeof(double) * (size_t)frames * 3 * (size_t)(modules + 1));
    if (!euler_deg || !joint || !twist || !xyz || !matrix || !rpy) {
        fprintf(stderr, "bench_core: out of memory\n");
        return 1;
    }
    settings.modules = modules;
    settings.tool_xyz_mm[2] = 40.0;
    if (ss_robot_initialise(&robot, &settings) != SS_OK) {
        fprintf(stderr, "bench_core: ss_robot_initialise failed\n");
        return 1;
    }
    /* A bent robot on a yawed, tilted base (the same formula as bench/run.py's bench_frame). */
    for (i = 0; i <= modules; ++i) {
        frame_deg[i][0] = 10.0 + 3.0 * i;
        frame_deg[i][1] = -15.0 + 2.0 * i;
        frame_deg[i][2] = 120.0 + 7.0 * i;
    }
    for (f = 0; f < frames; ++f) memcpy(euler_deg + f * 3 * (modules + 1), frame_deg, sizeof(double) * 3 * (size_t)(modules + 1));
    shape.joint_deg = joint;
    shape.twist_deg = twist;
    shape.xyz_mm = xyz;
    shape.matrix = matrix;
    shape.rpy_deg = rpy;

    for (k = 0; k < iterations / 10 + 1; ++k) { /* warm-up */
        run(&robot, frames, euler_deg, &shape);
        CLOBBER_MEMORY();
    }
    for (r = 0; r < repeats; ++r) {
        const double start = now_s();
        for (k = 0; k < iterations; ++k) {
            if (run(&robot, frames, euler_deg, &shape) != SS_OK) {
                fprintf(stderr, "bench_core: the pipeline failed\n");
                return 1;
            }
            CLOBBER_MEMORY();
        }
        {
            const double elapsed = now_s() - start;
            printf("ns_per_frame %.3f\n", 1e9 * elapsed / (double)iterations / (double)frames);
        }
    }
    {
        const double *g = xyz + 3 * (size_t)((frames - 1) * (modules + 1) + modules); /* the last frame's G */
        printf("g_xyz_mm %.17g %.17g %.17g\n", g[0], g[1], g[2]);
    }
    return 0;
}
