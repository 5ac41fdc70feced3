/*
 * Private: per-item arithmetic, the one copy of each formula. The public per-step functions
 * (ss_rotation.c, ss_joint.c) call these with the full sincos and atan2; the block pipeline
 * (ss_pipeline_impl.h) calls them in its loops with the branch-free kernels, so both compute
 * the same thing operation for operation.
 */
#ifndef SS_ITEMS_H
#define SS_ITEMS_H

#include "snakesense/ss_joint.h"
#include "snakesense/ss_rotation.h"
#include "ss_math.h"

/* Helpers are inlined into every pipeline variant's loops (a call would stop the vectoriser). */
#if defined(__GNUC__) || defined(__clang__)
#define SS_ITEM static inline __attribute__((always_inline))
#else
#define SS_ITEM static inline
#endif

/* Matrix of the U-joint rotation from the cosines and sines of its two angles. */
SS_ITEM void item_joint_matrix(ss_joint_order order, const ss_real cs[4], ss_real m[9]) {
    const ss_real cx = cs[0], sx = cs[1], cy = cs[2], sy = cs[3];
    if (order == SS_JOINT_ORDER_YX) { /* Ry(y) * Rx(x) */
        m[0] = cy;  m[1] = sy * sx; m[2] = sy * cx;
        m[3] = 0;   m[4] = cx;      m[5] = -sx;
        m[6] = -sy; m[7] = cy * sx; m[8] = cy * cx;
    } else { /* Rx(x) * Ry(y) */
        m[0] = cy;       m[1] = 0;  m[2] = sy;
        m[3] = sx * sy;  m[4] = cx; m[5] = -sx * cy;
        m[6] = -cx * sy; m[7] = sx; m[8] = cx * cy;
    }
}

/* c = a * b for row-major 3x3 matrices (ss_matrix_multiply); inlined, the chain's state stays in registers. */
SS_ITEM void item_multiply(const ss_real a[9], const ss_real b[9], ss_real c[9]) {
    int i, j;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            c[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
        }
    }
}

/* Row-major 3x3 entry e of a matrix at a whose entries lie `stride` apart (1: an ss_real[9]). */
#define SS_AT(a, e) ((a)[(size_t)(e) * (stride)])

/* The elementary functions an item is computed with: the full ones, or the pipeline's kernels. */
typedef void (*item_sincos_fn)(ss_real deg, ss_real *s, ss_real *c);
/* Three atan2 (radians): non-zero if the kernel's special cases need the full functions. */
typedef ss_flag (*item_atan2x3_fn)(const ss_real y[3], const ss_real x[3], ss_real r[3]);

/* R = Rz(yaw) Ry(pitch) Rx(roll) (ss_matrix_from_euler_deg); non-zero if the sincos kernel does not apply. */
SS_ITEM ss_flag item_matrix_from_euler(const ss_real v[3], ss_real *m, size_t stride, item_sincos_fn sincos) {
    ss_real ca, sa, cb, sb, cg, sg;
    sincos(v[0], &sa, &ca);
    sincos(v[1], &sb, &cb);
    sincos(v[2], &sg, &cg);
    SS_AT(m, 0) = cg * cb;
    SS_AT(m, 1) = cg * sb * sa - sg * ca;
    SS_AT(m, 2) = cg * sb * ca + sg * sa;
    SS_AT(m, 3) = sg * cb;
    SS_AT(m, 4) = sg * sb * sa + cg * ca;
    SS_AT(m, 5) = sg * sb * ca - cg * sa;
    SS_AT(m, 6) = -sb;
    SS_AT(m, 7) = cb * sa;
    SS_AT(m, 8) = cb * ca;
    return SS_SINCOS_DEG_SPECIAL(v[0]) | SS_SINCOS_DEG_SPECIAL(v[1]) | SS_SINCOS_DEG_SPECIAL(v[2]);
}

/* Rotation of a quaternion whose norm was checked (ss_matrix_from_quaternion): normalises by 2/|q|^2. */
SS_ITEM void item_matrix_from_quaternion(const ss_real q[4], ss_real *m, size_t stride) {
    const ss_real w = q[0], x = q[1], y = q[2], z = q[3];
    const ss_real n2 = w * w + x * x + y * y + z * z;
    const ss_real s = SS_C(2.0) / n2;
    const ss_real xx = x * x * s, yy = y * y * s, zz = z * z * s;
    const ss_real xy = x * y * s, xz = x * z * s, yz = y * z * s;
    const ss_real wx = w * x * s, wy = w * y * s, wz = w * z * s;
    SS_AT(m, 0) = SS_C(1.0) - (yy + zz);
    SS_AT(m, 1) = xy - wz;
    SS_AT(m, 2) = xz + wy;
    SS_AT(m, 3) = xy + wz;
    SS_AT(m, 4) = SS_C(1.0) - (xx + zz);
    SS_AT(m, 5) = yz - wx;
    SS_AT(m, 6) = xz - wy;
    SS_AT(m, 7) = yz + wx;
    SS_AT(m, 8) = SS_C(1.0) - (xx + yy);
}

/*
 * The entries of lower_from_upper = a^T b (ss_matrix_relative) that the U-joint extraction
 * reads, as sine/cosine pairs (ss_joint_from_matrix, docs/conventions.md): theta_y =
 * atan2(e[0], e[1]), theta_x = atan2(e[2], e[3]), twist = atan2(e[4], |(e[0], e[1])|).
 * With a the identity and stride 1 this reads them straight off b.
 */
SS_ITEM void item_joint_entries(ss_joint_order order, const ss_real *a, const ss_real *b, size_t stride,
                                ss_real e[5]) {
#define SS_REL(i, j) (SS_AT(a, i) * SS_AT(b, j) + SS_AT(a, 3 + (i)) * SS_AT(b, 3 + (j)) + SS_AT(a, 6 + (i)) * SS_AT(b, 6 + (j)))
    if (order == SS_JOINT_ORDER_YX) { /* r = Ry(y) Rz(t) Rx(x):  r00 = cy ct, r20 = -sy ct, r11 = cx ct, r12 = -sx ct, r10 = st */
        e[0] = -SS_REL(2, 0);
        e[1] = SS_REL(0, 0);
        e[2] = -SS_REL(1, 2);
        e[3] = SS_REL(1, 1);
        e[4] = SS_REL(1, 0);
    } else { /* r = Rx(x) Rz(t) Ry(y):  r00 = cy ct, r02 = sy ct, r11 = cx ct, r21 = sx ct, r01 = -st */
        e[0] = SS_REL(0, 2);
        e[1] = SS_REL(0, 0);
        e[2] = SS_REL(2, 1);
        e[3] = SS_REL(1, 1);
        e[4] = -SS_REL(0, 1);
    }
#undef SS_REL
}

/* The same entries of a relative rotation given whole (ss_joint_from_matrix). */
SS_ITEM void item_joint_entries_of(ss_joint_order order, const ss_real r[9], ss_real e[5]) {
    if (order == SS_JOINT_ORDER_YX) {
        e[0] = -r[6], e[1] = r[0], e[2] = -r[5], e[3] = r[4], e[4] = r[3];
    } else {
        e[0] = r[2], e[1] = r[0], e[2] = r[7], e[3] = r[4], e[4] = -r[1];
    }
}

/*
 * The nearest U-joint from those entries: angles {theta_x, theta_y, twist} in degrees and its
 * cos/sin {cx, sx, cy, sy} ((1, 0) for a zero vector); non-zero if the atan2 kernel does not apply.
 */
SS_ITEM ss_flag item_joint(const ss_real e[5], ss_real angle_deg[3], ss_real cs[4], item_atan2x3_fn atan2_rad) {
    const ss_real ry = SS_SQRT(e[1] * e[1] + e[0] * e[0]), rx = SS_SQRT(e[3] * e[3] + e[2] * e[2]);
    const int py = ry > SS_C(0.0), px = rx > SS_C(0.0);
    const ss_real iy = SS_C(1.0) / (py ? ry : SS_C(1.0)), ix = SS_C(1.0) / (px ? rx : SS_C(1.0));
    const ss_real y[3] = {e[2], e[0], e[4]}, x[3] = {e[3], e[1], ry};
    ss_real r[3];
    const ss_flag special = atan2_rad(y, x, r);
    angle_deg[0] = r[0] * SS_DEG_FROM_RAD;
    angle_deg[1] = r[1] * SS_DEG_FROM_RAD;
    angle_deg[2] = r[2] * SS_DEG_FROM_RAD;
    /* selects of values, see ss_atan2_reduce */
    cs[0] = (px ? e[3] : SS_C(1.0)) * ix;
    cs[1] = (px ? e[2] : SS_C(0.0)) * ix;
    cs[2] = (py ? e[1] : SS_C(1.0)) * iy;
    cs[3] = (py ? e[0] : SS_C(0.0)) * iy;
    return special;
}

/*
 * ZYX Euler angles (ss_euler_deg_from_matrix) from entries 0, 1, 3, 4, 6, 7, 8 of a rotation;
 * non-zero if the atan2 kernel does not apply.
 */
SS_ITEM ss_flag item_euler(ss_real m0, ss_real m1, ss_real m3, ss_real m4, ss_real m6, ss_real m7, ss_real m8,
                           ss_real rpy_deg[3], item_atan2x3_fn atan2_rad) {
    const ss_real cos_pitch = SS_SQRT(m0 * m0 + m3 * m3);
    const int lock = !(cos_pitch > SS_GIMBAL_EPSILON); /* gimbal lock: roll = 0, all of it in yaw */
    const ss_real y[3] = {m7, -m6, lock ? -m1 : m3}, x[3] = {m8, cos_pitch, lock ? m4 : m0};
    ss_real r[3], roll, yaw;
    const ss_flag special = atan2_rad(y, x, r);
    roll = r[0] * SS_DEG_FROM_RAD;
    yaw = r[2] * SS_DEG_FROM_RAD;
    /* (-180, 180]: atan2(-0, x < 0) is -180. x - 0 is x exactly, -0 included. */
    roll = roll - (roll <= SS_C(-180.0) ? SS_C(-360.0) : SS_C(0.0));
    rpy_deg[0] = lock ? SS_C(0.0) : roll;
    rpy_deg[1] = r[1] * SS_DEG_FROM_RAD;
    rpy_deg[2] = yaw - (yaw <= SS_C(-180.0) ? SS_C(-360.0) : SS_C(0.0));
    return special;
}

#endif /* SS_ITEMS_H */
