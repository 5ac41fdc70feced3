/**
 * @file snakesense.h
 * @brief The snakesense core in one include. C99, no heap, no I/O.
 *
 * Modules (one prefix each):
 *  - ss_types.h     scalar type (float/double), status codes
 *  - ss_rotation.h  ss_matrix_* / ss_euler_* / ss_quaternion_*: rotation conversions
 *  - ss_joint.h     ss_joint_*: universal-joint angles and residual twist
 *  - ss_shape.h     ss_robot_*, ss_forward*, ss_shape_*: kinematics and the pipeline
 *  - ss_chain.h     ss_chain_*: the chain estimator (all joints at once from all sensors)
 *  - ss_wt901.h     ss_wt901_*: the WT901 serial protocol (streaming parser, command encoder)
 *  - ss_can.h       ss_can_*: the snakesense CAN protocol and WitMotion CAN frames
 */
#ifndef SNAKESENSE_H
#define SNAKESENSE_H

#include "ss_can.h"
#include "ss_chain.h"
#include "ss_joint.h"
#include "ss_rotation.h"
#include "ss_shape.h"
#include "ss_types.h"
#include "ss_wt901.h"

#define SS_VERSION_MAJOR 0
#define SS_VERSION_MINOR 1
#define SS_VERSION_PATCH 0

#endif /* SNAKESENSE_H */
