#include "snakesense/ss_shape.h"

#include <string.h>

#include "snakesense/ss_rotation.h"
#include "ss_math.h"
#include "ss_pipeline.h"

const ss_robot_settings ss_robot_settings_default = {
    4, SS_JOINT_ORDER_YX, SS_C(25.0), SS_C(25.0), {SS_C(0.0), SS_C(0.0), SS_C(0.0)}, {SS_C(0.0), SS_C(0.0), SS_C(0.0)}};

static int length_ok(ss_real v) { return SS_FINITE(v) && v >= SS_C(0.0); }

ss_status ss_robot_initialise(ss_robot *robot, const ss_robot_settings *s) {
    int j;
    if (robot == NULL || s == NULL) return SS_ERROR_ARGUMENT;
    if (s->modules < 1 || s->modules > SS_MAX_MODULES) return SS_ERROR_RANGE;
    if (s->joint_order != SS_JOINT_ORDER_YX && s->joint_order != SS_JOINT_ORDER_XY) return SS_ERROR_ARGUMENT;
    if (!SS_FINITE(s->d1_mm) || !SS_FINITE(s->d2_mm)) return SS_ERROR_NOT_FINITE;
    if (!length_ok(s->d1_mm) || !length_ok(s->d2_mm)) return SS_ERROR_RANGE;
    for (j = 0; j < 3; ++j) {
        if (!SS_FINITE(s->tool_xyz_mm[j]) || !SS_FINITE(s->tool_rpy_deg[j])) return SS_ERROR_NOT_FINITE;
    }
    robot->modules = s->modules;
    robot->joint_order = s->joint_order;
    for (j = 0; j < SS_MAX_MODULES; ++j) {
        robot->d1_mm[j] = s->d1_mm;
        robot->d2_mm[j] = s->d2_mm;
    }
    for (j = 0; j < 3; ++j) robot->tool_xyz_mm[j] = s->tool_xyz_mm[j];
    ss_matrix_from_euler_deg(s->tool_rpy_deg, robot->pn_from_g);
    memset(robot->mounted, 0, sizeof robot->mounted);
    return SS_OK;
}

ss_status ss_robot_set_mounting(ss_robot *robot, int platform, const ss_real rpy_deg[3]) {
    if (robot == NULL || rpy_deg == NULL || platform < 0 || platform > robot->modules) return SS_ERROR_ARGUMENT;
    if (!SS_FINITE(rpy_deg[0]) || !SS_FINITE(rpy_deg[1]) || !SS_FINITE(rpy_deg[2])) return SS_ERROR_NOT_FINITE;
    ss_matrix_from_euler_deg(rpy_deg, robot->platform_from_sensor[platform]);
    robot->mounted[platform] = rpy_deg[0] != SS_C(0.0) || rpy_deg[1] != SS_C(0.0) || rpy_deg[2] != SS_C(0.0);
    return SS_OK;
}

ss_status ss_robot_set_module(ss_robot *robot, int module, ss_real d1_mm, ss_real d2_mm) {
    if (robot == NULL || module < 1 || module > robot->modules) return SS_ERROR_ARGUMENT;
    if (!SS_FINITE(d1_mm) || !SS_FINITE(d2_mm)) return SS_ERROR_NOT_FINITE;
    if (!length_ok(d1_mm) || !length_ok(d2_mm)) return SS_ERROR_RANGE;
    robot->d1_mm[module - 1] = d1_mm;
    robot->d2_mm[module - 1] = d2_mm;
    return SS_OK;
}

/* ---- the pipeline: every entry point runs ss_pipeline_run (ss_pipeline.c) ---- */

ss_status ss_forward(const ss_robot *robot, const ss_real *joint_deg, const ss_shape *out) {
    return ss_pipeline_run(robot, SS_PIPELINE_JOINTS, 1, joint_deg, out, NULL, SS_PIPELINE_AUTO);
}

ss_status ss_shape_from_euler(const ss_robot *robot, const ss_real *euler_deg, const ss_shape *out) {
    return ss_pipeline_run(robot, SS_PIPELINE_EULER, 1, euler_deg, out, NULL, SS_PIPELINE_AUTO);
}

ss_status ss_shape_from_quaternion(const ss_robot *robot, const ss_real *wxyz, const ss_shape *out) {
    return ss_pipeline_run(robot, SS_PIPELINE_QUATERNION, 1, wxyz, out, NULL, SS_PIPELINE_AUTO);
}

ss_status ss_shape_from_matrix(const ss_robot *robot, const ss_real *world_from_sensor, const ss_shape *out) {
    return ss_pipeline_run(robot, SS_PIPELINE_MATRIX, 1, world_from_sensor, out, NULL, SS_PIPELINE_AUTO);
}

ss_status ss_shape_from_euler_batch(const ss_robot *robot, size_t frames, const ss_real *euler_deg,
                                    const ss_shape *out, size_t *failed_frame) {
    return ss_pipeline_run(robot, SS_PIPELINE_EULER, frames, euler_deg, out, failed_frame, SS_PIPELINE_AUTO);
}

ss_status ss_shape_from_quaternion_batch(const ss_robot *robot, size_t frames, const ss_real *wxyz,
                                         const ss_shape *out, size_t *failed_frame) {
    return ss_pipeline_run(robot, SS_PIPELINE_QUATERNION, frames, wxyz, out, failed_frame, SS_PIPELINE_AUTO);
}

ss_status ss_shape_from_matrix_batch(const ss_robot *robot, size_t frames, const ss_real *world_from_sensor,
                                     const ss_shape *out, size_t *failed_frame) {
    return ss_pipeline_run(robot, SS_PIPELINE_MATRIX, frames, world_from_sensor, out, failed_frame,
                           SS_PIPELINE_AUTO);
}

ss_status ss_forward_batch(const ss_robot *robot, size_t frames, const ss_real *joint_deg, const ss_shape *out,
                           size_t *failed_frame) {
    return ss_pipeline_run(robot, SS_PIPELINE_JOINTS, frames, joint_deg, out, failed_frame, SS_PIPELINE_AUTO);
}

const char *ss_shape_simd(void) {
    switch (ss_pipeline_best_variant()) {
    case SS_PIPELINE_AVX512: return "avx512";
    case SS_PIPELINE_AVX2: return "avx2";
    default: return "portable";
    }
}
