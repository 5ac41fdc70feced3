#include "snakesense/ss_joint.h"

#include "ss_items.h"
#include "ss_math.h"

ss_status ss_joint_from_matrix(ss_joint_order order, const ss_real r[9], ss_joint *joint, ss_real nearest[9]) {
    ss_real e[5], angle_deg[3], cs[4];
    if (r == NULL || joint == NULL || (order != SS_JOINT_ORDER_YX && order != SS_JOINT_ORDER_XY))
        return SS_ERROR_ARGUMENT;
    item_joint_entries_of(order, r, e);
    (void)item_joint(e, angle_deg, cs, SS_ATAN2_3);
    joint->theta_x_deg = angle_deg[0];
    joint->theta_y_deg = angle_deg[1];
    joint->twist_deg = angle_deg[2];
    if (nearest != NULL) item_joint_matrix(order, cs, nearest);
    return SS_OK;
}

ss_status ss_matrix_from_joint(ss_joint_order order, ss_real theta_x_deg, ss_real theta_y_deg, ss_real m[9]) {
    ss_real cx, sx, cy, sy;
    if (m == NULL || (order != SS_JOINT_ORDER_YX && order != SS_JOINT_ORDER_XY)) return SS_ERROR_ARGUMENT;
    if (!SS_FINITE(theta_x_deg) || !SS_FINITE(theta_y_deg)) return SS_ERROR_NOT_FINITE;
    SS_SINCOS_DEG(theta_x_deg, &sx, &cx);
    SS_SINCOS_DEG(theta_y_deg, &sy, &cy);
    {
        const ss_real cs[4] = {cx, sx, cy, sy};
        item_joint_matrix(order, cs, m);
    }
    return SS_OK;
}
