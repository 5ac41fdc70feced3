/**
 * @file ss_rotation.h
 * @brief Rotation matrices from and to WT901 Euler angles and unit quaternions.
 *
 * Matrices are 3x3, row-major, `ss_real m[9]`, m[3*row + col]. A matrix named
 * `a_from_b` maps vectors given in frame b to frame a (its columns are b's axes
 * expressed in a). Sensor orientations are world_from_platform.
 *
 * Euler angles follow the WT901: roll about x, pitch about y, yaw about z,
 * R = Rz(yaw) * Ry(pitch) * Rx(roll), in degrees, stored as rpy_deg[3] =
 * {roll, pitch, yaw}. See docs/conventions.md.
 */
#ifndef SS_ROTATION_H
#define SS_ROTATION_H

#include "ss_types.h"

#ifdef __cplusplus
extern "C" {
#endif

/** A quaternion whose norm is within 1 +- this is normalised; beyond it is rejected. */
#define SS_QUATERNION_NORM_TOLERANCE 0.1

/**
 * Rotation matrix R = Rz(yaw) * Ry(pitch) * Rx(roll) (the paper's Eq. 2).
 * @param rpy_deg {roll, pitch, yaw} in degrees, any finite values (wraps freely).
 * @param matrix  output, row-major 3x3.
 */
void ss_matrix_from_euler_deg(const ss_real rpy_deg[3], ss_real matrix[9]);

/**
 * Rotation matrix of a unit quaternion {w, x, y, z} (Hamilton, w scalar first).
 * q and -q give the same matrix. Input is normalised first.
 * @return SS_OK; SS_ERROR_NOT_FINITE for NaN/inf; SS_ERROR_NOT_UNIT when
 *         | |q| - 1 | > SS_QUATERNION_NORM_TOLERANCE (matrix left untouched).
 */
ss_status ss_matrix_from_quaternion(const ss_real wxyz[4], ss_real matrix[9]);

/**
 * ZYX Euler angles of a rotation matrix (the paper's Eq. 8), in degrees:
 * roll, yaw in (-180, 180], pitch in [-90, 90].
 * Gimbal lock: when cos(pitch) is below SS_GIMBAL_EPSILON the roll and yaw axes
 * coincide; roll is set to 0 and the whole rotation about that axis goes to yaw.
 * Always finite for a finite matrix.
 */
void ss_euler_deg_from_matrix(const ss_real matrix[9], ss_real rpy_deg[3]);

/** Threshold on cos(pitch) below which ss_euler_deg_from_matrix treats the matrix as gimbal-locked. */
#ifdef SS_USE_FLOAT
#define SS_GIMBAL_EPSILON 1e-6f
#else
#define SS_GIMBAL_EPSILON 1e-12
#endif

/**
 * Unit quaternion {w, x, y, z} of a rotation matrix, with w >= 0.
 */
void ss_quaternion_from_matrix(const ss_real matrix[9], ss_real wxyz[4]);

/**
 * Relative rotation of the upper platform in the lower platform's frame:
 * lower_from_upper = world_from_lower^T * world_from_upper.
 * (The paper's Eq. 3 prints R_upper * R_lower^T, which is the same rotation
 * expressed in the world frame; joint angles need this one.)
 */
void ss_matrix_relative(const ss_real world_from_lower[9], const ss_real world_from_upper[9],
                        ss_real lower_from_upper[9]);

/** c = a * b for row-major 3x3 matrices; c must not alias a or b. */
void ss_matrix_multiply(const ss_real a[9], const ss_real b[9], ss_real c[9]);

/** c = a * b^T for row-major 3x3 matrices; c must not alias a or b. */
void ss_matrix_multiply_transposed(const ss_real a[9], const ss_real b[9], ss_real c[9]);

#ifdef __cplusplus
}
#endif

#endif /* SS_ROTATION_H */
