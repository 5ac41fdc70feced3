/**
 * @file ss_joint.h
 * @brief Universal-joint angles from a relative rotation, and back.
 *
 * A module's U-joint has two revolute axes. Joint order "yx" means the joint
 * rotation is Ry(theta_y) * Rx(theta_x) (the paper's Eq. 4); "xy" means
 * Rx(theta_x) * Ry(theta_y).
 *
 * A measured relative rotation always carries a little twist that a U-joint
 * cannot make. ss_joint_angles_from_matrix returns the angles of the U-joint
 * rotation nearest to it (least geodesic distance on SO(3)) and the residual
 * twist: for order yx every rotation factors exactly as
 *     R = Ry(theta_y) * Rz(twist) * Rx(theta_x),
 * twist being a rotation about the cross-piece's normal, and for |twist| < 90 deg
 * Ry(theta_y) * Rx(theta_x) is the nearest U-joint rotation, at geodesic
 * distance |twist|. For order xy: R = Rx(theta_x) * Rz(twist) * Ry(theta_y).
 * The derivation is in docs/conventions.md.
 */
#ifndef SS_JOINT_H
#define SS_JOINT_H

#include "ss_types.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Order of a U-joint's two rotations. */
typedef enum {
    SS_JOINT_ORDER_YX = 0, /**< R = Ry(theta_y) * Rx(theta_x), the paper's Eq. 4 */
    SS_JOINT_ORDER_XY = 1  /**< R = Rx(theta_x) * Ry(theta_y) */
} ss_joint_order;

/** One U-joint's state. */
typedef struct {
    ss_real theta_x_deg; /**< rotation about the module's x axis, degrees */
    ss_real theta_y_deg; /**< rotation about the module's y axis, degrees */
    ss_real twist_deg;   /**< signed residual twist about the cross-piece normal, degrees (0 for an exact U-joint rotation) */
} ss_joint;

/**
 * Nearest U-joint rotation to lower_from_upper, as angles plus residual twist.
 * Angles in (-180, 180]; twist in [-90, 90].
 * @param nearest optional (may be NULL): the nearest U-joint rotation matrix itself.
 */
ss_status ss_joint_from_matrix(ss_joint_order order, const ss_real lower_from_upper[9], ss_joint *joint,
                               ss_real nearest[9]);

/** U-joint rotation matrix for the given angles (degrees); the twist field is ignored. */
ss_status ss_matrix_from_joint(ss_joint_order order, ss_real theta_x_deg, ss_real theta_y_deg, ss_real matrix[9]);

#ifdef __cplusplus
}
#endif

#endif /* SS_JOINT_H */
