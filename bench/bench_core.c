/*
 * Per-frame latency of the C core's whole pipeline, ss_shape_from_euler: n+1 sensor
 * Euler angles -> joint angles, twists and every pose (positions, matrices, ZYX angles),
 * the same work as robot.shape(e, out=out) in Python. bench/run.py builds and runs this.
 *
 *     bench_core MODULES ITERATIONS REPEATS
 *
 * Robot: MODULES modules, d1 = d2 = 25 mm, order yx, tool (0, 0, 40) mm, as in bench/run.py.
 * Input: one fixed frame of sensor angles (the one bench/run.py times in Python).
 * Prints one line per repeat, "ns_per_frame <value>", then "g_xyz_mm <x> <y> <z>" of the frame
 * (bench/run.py checks it against Python's result for the same frame).
 */
#define _POSIX_C_SOURCE 199309L

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "snakesense/snakesense.h"
#include "bench_timing.h"



int main(int argc, char **argv) {
    static double euler_deg[SS_MAX_MODULES + 1][3];
    static double joint[SS_MAX_MODULES][2], twist[SS_MAX_MODULES];
    static double xyz[SS_MAX_MODULES + 1][3], matrix[SS_MAX_MODULES + 1][9], rpy[SS_MAX_MODULES + 1][3];
    ss_robot robot;
    ss_robot_settings settings = ss_robot_settings_default;
    ss_shape shape;
    long iterations, k;
    int modules, repeats, r, i;

    if (argc != 4) {
        fprintf(stderr, "usage: %s MODULES ITERATIONS REPEATS\n", argv[0]);
        return 2;
    }
    modules = atoi(argv[1]);
    iterations = atol(argv[2]);
    repeats = atoi(argv[3]);
    if (modules < 1 || modules > SS_MAX_MODULES || iterations < 1 || repeats < 1) {
        fprintf(stderr, "bench_core: MODULES must be 1..%d, ITERATIONS and REPEATS >= 1\n", SS_MAX_MODULES);
        return 2;
    }
    settings.modules = modules;
    settings.tool_xyz_mm[2] = 40.0;
    if (ss_robot_initialise(&robot, &settings) != SS_OK) {
        fprintf(stderr, "bench_core: ss_robot_initialise failed\n");
        return 1;
    }
    /* A bent robot on a yawed, tilted base (the same formula as bench/run.py's bench_frame). */
    for (i = 0; i <= modules; ++i) {
        euler_deg[i][0] = 10.0 + 3.0 * i;
        euler_deg[i][1] = -15.0 + 2.0 * i;
        euler_deg[i][2] = 120.0 + 7.0 * i;
    }
    shape.joint_deg = &joint[0][0];
    shape.twist_deg = twist;
    shape.xyz_mm = &xyz[0][0];
    shape.matrix = &matrix[0][0];
    shape.rpy_deg = &rpy[0][0];

    for (k = 0; k < iterations / 10 + 1; ++k) { /* warm-up */
        ss_shape_from_euler(&robot, &euler_deg[0][0], &shape);
        CLOBBER_MEMORY();
    }
    for (r = 0; r < repeats; ++r) {
        const double start = now_s();
        for (k = 0; k < iterations; ++k) {
            if (ss_shape_from_euler(&robot, &euler_deg[0][0], &shape) != SS_OK) {
                fprintf(stderr, "bench_core: ss_shape_from_euler failed\n");
                return 1;
            }
            CLOBBER_MEMORY();
        }
        {
            const double elapsed = now_s() - start;
            printf("ns_per_frame %.3f\n", 1e9 * elapsed / (double)iterations);
        }
    }
    printf("g_xyz_mm %.17g %.17g %.17g\n", xyz[modules][0], xyz[modules][1], xyz[modules][2]);
    return 0;
}
