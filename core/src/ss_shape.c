#include "snakesense/ss_shape.h"

#include <string.h>

#include "snakesense/ss_rotation.h"
#include "ss_math.h"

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

/* ---- the kinematic chain, shared by every entry point ---- */

typedef struct {
    ss_real p0_from_body[9]; /* orientation of the last placed body */
    ss_real xyz_mm[3];       /* its origin */
} chain_state;

static void chain_start(chain_state *c) {
    static const ss_real identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    memcpy(c->p0_from_body, identity, sizeof identity);
    c->xyz_mm[0] = c->xyz_mm[1] = c->xyz_mm[2] = SS_C(0.0);
}

static void write_body(const chain_state *c, const ss_shape *out, int body) {
    if (out->xyz_mm != NULL) {
        ss_real *p = out->xyz_mm + 3 * body;
        p[0] = c->xyz_mm[0];
        p[1] = c->xyz_mm[1];
        p[2] = c->xyz_mm[2];
    }
    if (out->matrix != NULL) memcpy(out->matrix + 9 * body, c->p0_from_body, sizeof c->p0_from_body);
    if (out->rpy_deg != NULL) ss_euler_deg_from_matrix(c->p0_from_body, out->rpy_deg + 3 * body);
}

/* Module j (0-based): translate d1 along the lower z, rotate by the joint, translate d2 along the new z. */
static void chain_module(const ss_robot *robot, int j, const ss_real joint_matrix[9], chain_state *c,
                         const ss_shape *out) {
    ss_real next[9];
    const ss_real d1 = robot->d1_mm[j], d2 = robot->d2_mm[j];
    const ss_real *lo = c->p0_from_body;
    ss_matrix_multiply(lo, joint_matrix, next);
    c->xyz_mm[0] += d1 * lo[2] + d2 * next[2];
    c->xyz_mm[1] += d1 * lo[5] + d2 * next[5];
    c->xyz_mm[2] += d1 * lo[8] + d2 * next[8];
    memcpy(c->p0_from_body, next, sizeof next);
    write_body(c, out, j);
}

/* G: the tool transform on top of Pn (Eq. 9). */
static void chain_tool(const ss_robot *robot, chain_state *c, const ss_shape *out) {
    ss_real g[9];
    const ss_real *r = c->p0_from_body, *t = robot->tool_xyz_mm;
    c->xyz_mm[0] += r[0] * t[0] + r[1] * t[1] + r[2] * t[2];
    c->xyz_mm[1] += r[3] * t[0] + r[4] * t[1] + r[5] * t[2];
    c->xyz_mm[2] += r[6] * t[0] + r[7] * t[1] + r[8] * t[2];
    ss_matrix_multiply(r, robot->pn_from_g, g);
    memcpy(c->p0_from_body, g, sizeof g);
    write_body(c, out, robot->modules);
}

static int robot_ok(const ss_robot *robot, const ss_shape *out) {
    return robot != NULL && out != NULL && out->joint_deg != NULL && robot->modules >= 1 &&
           robot->modules <= SS_MAX_MODULES;
}

ss_status ss_forward(const ss_robot *robot, const ss_real *joint_deg, const ss_shape *out) {
    chain_state c;
    ss_real m[9];
    int j;
    ss_status st;
    if (!robot_ok(robot, out) || joint_deg == NULL) return SS_ERROR_ARGUMENT;
    chain_start(&c);
    for (j = 0; j < robot->modules; ++j) {
        st = ss_matrix_from_joint(robot->joint_order, joint_deg[2 * j], joint_deg[2 * j + 1], m);
        if (st != SS_OK) return st;
        if (out->joint_deg != joint_deg) {
            out->joint_deg[2 * j] = joint_deg[2 * j];
            out->joint_deg[2 * j + 1] = joint_deg[2 * j + 1];
        }
        if (out->twist_deg != NULL) out->twist_deg[j] = SS_C(0.0);
        chain_module(robot, j, m, &c, out);
    }
    chain_tool(robot, &c, out);
    return SS_OK;
}

/* ---- sensor orientations in three encodings ---- */

typedef enum { INPUT_EULER_DEG, INPUT_QUATERNION, INPUT_MATRIX } input_kind;

static const int input_width[3] = {3, 4, 9};

static ss_status sensor_reading(input_kind kind, const ss_real *v, ss_real m[9]) {
    int k;
    switch (kind) {
    case INPUT_EULER_DEG:
        if (!SS_FINITE(v[0]) || !SS_FINITE(v[1]) || !SS_FINITE(v[2])) return SS_ERROR_NOT_FINITE;
        ss_matrix_from_euler_deg(v, m);
        return SS_OK;
    case INPUT_QUATERNION:
        return ss_matrix_from_quaternion(v, m);
    case INPUT_MATRIX:
        for (k = 0; k < 9; ++k) {
            if (!SS_FINITE(v[k])) return SS_ERROR_NOT_FINITE;
            m[k] = v[k];
        }
        return SS_OK;
    }
    return SS_ERROR_ARGUMENT;
}

/* world_from_platform of platform `sensor` from its reading and its mounting. */
static ss_status sensor_matrix(const ss_robot *robot, input_kind kind, const ss_real *in, int sensor, ss_real m[9]) {
    ss_real world_from_sensor[9];
    ss_status st;
    if (!robot->mounted[sensor]) return sensor_reading(kind, in + input_width[kind] * sensor, m);
    st = sensor_reading(kind, in + input_width[kind] * sensor, world_from_sensor);
    if (st != SS_OK) return st;
    ss_matrix_multiply_transposed(world_from_sensor, robot->platform_from_sensor[sensor], m);
    return SS_OK;
}

static ss_status shape_one(const ss_robot *robot, input_kind kind, const ss_real *in, const ss_shape *out) {
    ss_real buf_a[9], buf_b[9], rel[9], nearest[9];
    ss_real *lower = buf_a, *upper = buf_b, *swap;
    ss_joint joint = {0, 0, 0};
    chain_state c;
    int j;
    ss_status st;
    if (!robot_ok(robot, out) || in == NULL) return SS_ERROR_ARGUMENT;
    st = sensor_matrix(robot, kind, in, 0, lower);
    if (st != SS_OK) return st;
    chain_start(&c);
    for (j = 0; j < robot->modules; ++j) {
        st = sensor_matrix(robot, kind, in, j + 1, upper);
        if (st != SS_OK) return st;
        ss_matrix_relative(lower, upper, rel); /* P(j-1)_from_Pj = R_P(j-1)^T * R_Pj */
        ss_joint_from_matrix(robot->joint_order, rel, &joint, nearest);
        out->joint_deg[2 * j] = joint.theta_x_deg;
        out->joint_deg[2 * j + 1] = joint.theta_y_deg;
        if (out->twist_deg != NULL) out->twist_deg[j] = joint.twist_deg;
        chain_module(robot, j, nearest, &c, out);
        swap = lower;
        lower = upper;
        upper = swap;
    }
    chain_tool(robot, &c, out);
    return SS_OK;
}

ss_status ss_shape_from_euler(const ss_robot *robot, const ss_real *euler_deg, const ss_shape *out) {
    return shape_one(robot, INPUT_EULER_DEG, euler_deg, out);
}

ss_status ss_shape_from_quaternion(const ss_robot *robot, const ss_real *wxyz, const ss_shape *out) {
    return shape_one(robot, INPUT_QUATERNION, wxyz, out);
}

ss_status ss_shape_from_matrix(const ss_robot *robot, const ss_real *world_from_sensor, const ss_shape *out) {
    return shape_one(robot, INPUT_MATRIX, world_from_sensor, out);
}

/* ---- batches ---- */

static ss_real *advance(ss_real *p, size_t by) { return p == NULL ? NULL : p + by; }

typedef enum { BATCH_EULER, BATCH_QUATERNION, BATCH_FORWARD } batch_kind;

static ss_status batch(const ss_robot *robot, batch_kind kind, size_t frames, const ss_real *in, const ss_shape *out,
                       size_t *failed_frame) {
    size_t f, in_width;
    size_t n, bodies;
    ss_shape cur;
    ss_status st = SS_OK;
    if (failed_frame != NULL) *failed_frame = 0;
    if (!robot_ok(robot, out) || in == NULL) return SS_ERROR_ARGUMENT;
    n = (size_t)robot->modules;
    bodies = n + 1;
    in_width = kind == BATCH_EULER ? 3 * bodies : kind == BATCH_QUATERNION ? 4 * bodies : 2 * n;
    cur = *out;
    for (f = 0; f < frames; ++f) {
        const ss_real *frame_in = in + f * in_width;
        switch (kind) {
        case BATCH_EULER: st = shape_one(robot, INPUT_EULER_DEG, frame_in, &cur); break;
        case BATCH_QUATERNION: st = shape_one(robot, INPUT_QUATERNION, frame_in, &cur); break;
        case BATCH_FORWARD: st = ss_forward(robot, frame_in, &cur); break;
        }
        if (st != SS_OK) {
            if (failed_frame != NULL) *failed_frame = f;
            return st;
        }
        cur.joint_deg += 2 * n;
        cur.twist_deg = advance(cur.twist_deg, n);
        cur.xyz_mm = advance(cur.xyz_mm, 3 * bodies);
        cur.matrix = advance(cur.matrix, 9 * bodies);
        cur.rpy_deg = advance(cur.rpy_deg, 3 * bodies);
    }
    if (failed_frame != NULL) *failed_frame = frames;
    return SS_OK;
}

ss_status ss_shape_from_euler_batch(const ss_robot *robot, size_t frames, const ss_real *euler_deg,
                                    const ss_shape *out, size_t *failed_frame) {
    return batch(robot, BATCH_EULER, frames, euler_deg, out, failed_frame);
}

ss_status ss_shape_from_quaternion_batch(const ss_robot *robot, size_t frames, const ss_real *wxyz,
                                         const ss_shape *out, size_t *failed_frame) {
    return batch(robot, BATCH_QUATERNION, frames, wxyz, out, failed_frame);
}

ss_status ss_forward_batch(const ss_robot *robot, size_t frames, const ss_real *joint_deg, const ss_shape *out,
                           size_t *failed_frame) {
    return batch(robot, BATCH_FORWARD, frames, joint_deg, out, failed_frame);
}
