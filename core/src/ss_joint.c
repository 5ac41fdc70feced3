#include "snakesense/ss_joint.h"

#include "ss_math.h"

/* (c, s) = (x, y) / r with r = |(x, y)|; (1, 0) when r is zero. */
static void unit2(ss_real x, ss_real y, ss_real r, ss_real *c, ss_real *s) {
    if (r > SS_C(0.0)) {
        const ss_real inv = SS_C(1.0) / r;
        *c = x * inv;
        *s = y * inv;
    } else {
        *c = SS_C(1.0);
        *s = SS_C(0.0);
    }
}

/* Matrix of the U-joint rotation from the cosines and sines of its two angles. */
static void joint_matrix(ss_joint_order order, ss_real cx, ss_real sx, ss_real cy, ss_real sy, ss_real m[9]) {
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

ss_status ss_joint_from_matrix(ss_joint_order order, const ss_real r[9], ss_joint *joint, ss_real nearest[9]) {
    ss_real cx, sx, cy, sy, ry, rx;
    if (r == NULL || joint == NULL) return SS_ERROR_ARGUMENT;
    if (order == SS_JOINT_ORDER_YX) {
        /* r = Ry(y) Rz(t) Rx(x):  r00 = cy ct, r20 = -sy ct, r11 = cx ct, r12 = -sx ct, r10 = st */
        ry = SS_SQRT(r[0] * r[0] + r[6] * r[6]);
        rx = SS_SQRT(r[4] * r[4] + r[5] * r[5]);
        joint->theta_y_deg = SS_ATAN2(-r[6], r[0]) * SS_DEG_FROM_RAD;
        joint->theta_x_deg = SS_ATAN2(-r[5], r[4]) * SS_DEG_FROM_RAD;
        joint->twist_deg = SS_ATAN2(r[3], ry) * SS_DEG_FROM_RAD;
        unit2(r[0], -r[6], ry, &cy, &sy);
        unit2(r[4], -r[5], rx, &cx, &sx);
    } else if (order == SS_JOINT_ORDER_XY) {
        /* r = Rx(x) Rz(t) Ry(y):  r00 = cy ct, r02 = sy ct, r11 = cx ct, r21 = sx ct, r01 = -st */
        ry = SS_SQRT(r[0] * r[0] + r[2] * r[2]);
        rx = SS_SQRT(r[4] * r[4] + r[7] * r[7]);
        joint->theta_y_deg = SS_ATAN2(r[2], r[0]) * SS_DEG_FROM_RAD;
        joint->theta_x_deg = SS_ATAN2(r[7], r[4]) * SS_DEG_FROM_RAD;
        joint->twist_deg = SS_ATAN2(-r[1], ry) * SS_DEG_FROM_RAD;
        unit2(r[0], r[2], ry, &cy, &sy);
        unit2(r[4], r[7], rx, &cx, &sx);
    } else {
        return SS_ERROR_ARGUMENT;
    }
    if (nearest != NULL) joint_matrix(order, cx, sx, cy, sy, nearest);
    return SS_OK;
}

ss_status ss_matrix_from_joint(ss_joint_order order, ss_real theta_x_deg, ss_real theta_y_deg, ss_real m[9]) {
    ss_real cx, sx, cy, sy;
    if (m == NULL || (order != SS_JOINT_ORDER_YX && order != SS_JOINT_ORDER_XY)) return SS_ERROR_ARGUMENT;
    if (!SS_FINITE(theta_x_deg) || !SS_FINITE(theta_y_deg)) return SS_ERROR_NOT_FINITE;
    SS_SINCOS_DEG(theta_x_deg, &sx, &cx);
    SS_SINCOS_DEG(theta_y_deg, &sy, &cy);
    joint_matrix(order, cx, sx, cy, sy, m);
    return SS_OK;
}
