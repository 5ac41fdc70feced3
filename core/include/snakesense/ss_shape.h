/**
 * @file ss_shape.h
 * @brief Robot description, forward kinematics and the whole shape-sensing pipeline.
 *
 * The robot: n modules in series. Module j (1..n) goes from platform P(j-1) to
 * platform Pj: translate d1 along P(j-1)'s z to the U-joint centre, rotate by the
 * joint (ss_joint.h), translate d2 along the new z to Pj (the paper's Eqs. 5-6,
 * with the d1 translation along z as the text says). The end-effector point G is
 * fixed to Pn by the tool transform (Eq. 9).
 *
 * All poses come out in the base platform's frame P0: position in mm, orientation
 * as the p0_from_body rotation matrix and as ZYX Euler angles in degrees.
 *
 * Usage:
 *     ss_robot robot;
 *     ss_robot_settings settings = ss_robot_settings_default;
 *     settings.modules = 10;
 *     ss_robot_initialise(&robot, &settings);
 *     ss_real joint[10][2], xyz[11][3], rpy[11][3];
 *     ss_shape shape = {&joint[0][0], NULL, &xyz[0][0], NULL, &rpy[0][0]};
 *     ss_shape_from_euler(&robot, &euler_deg[0][0], &shape);   // euler_deg[11][3]
 */
#ifndef SS_SHAPE_H
#define SS_SHAPE_H

#include "ss_joint.h"
#include "ss_types.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Everything needed to describe a robot whose modules are all alike. */
typedef struct {
    int modules;                /**< n, 1..SS_MAX_MODULES */
    ss_joint_order joint_order; /**< order of each U-joint's rotations */
    ss_real d1_mm;              /**< lower platform to U-joint centre, mm, >= 0 */
    ss_real d2_mm;              /**< U-joint centre to upper platform, mm, >= 0 */
    ss_real tool_xyz_mm[3];     /**< position of G in Pn's frame, mm */
    ss_real tool_rpy_deg[3];    /**< orientation of G relative to Pn, ZYX Euler degrees */
} ss_robot_settings;

/** The paper's n = 4 prototype proportions: 4 modules, d1 = d2 = 25 mm, order yx, G at Pn. */
extern const ss_robot_settings ss_robot_settings_default;

/** A robot, ready for the kinematics. Fill with ss_robot_initialise; edit modules with ss_robot_set_module. */
typedef struct {
    int modules;                   /**< n */
    ss_joint_order joint_order;    /**< order of each U-joint's rotations */
    ss_real d1_mm[SS_MAX_MODULES]; /**< per module j-1: lower platform to joint centre, mm */
    ss_real d2_mm[SS_MAX_MODULES]; /**< per module j-1: joint centre to upper platform, mm */
    ss_real tool_xyz_mm[3];        /**< G's origin in Pn, mm */
    ss_real pn_from_g[9];          /**< G's orientation in Pn, row-major rotation */
    /** Per platform 0..n: how its sensor is mounted, platform_from_sensor (row-major). */
    ss_real platform_from_sensor[SS_MAX_MODULES + 1][9];
    unsigned char mounted[SS_MAX_MODULES + 1]; /**< 0: sensor axes are the platform's (identity) */
} ss_robot;

/** Check settings and fill robot. @return SS_ERROR_ARGUMENT / SS_ERROR_RANGE / SS_ERROR_NOT_FINITE on bad settings. */
ss_status ss_robot_initialise(ss_robot *robot, const ss_robot_settings *settings);

/** Give module `module` (1..n) its own lengths, in mm (>= 0, finite). */
ss_status ss_robot_set_module(ss_robot *robot, int module, ss_real d1_mm, ss_real d2_mm);

/**
 * Declare how platform `platform` (0..n)'s sensor is mounted: the sensor's orientation
 * relative to the platform, platform_from_sensor = Rz(yaw) Ry(pitch) Rx(roll), degrees.
 * The pipeline then uses world_from_platform = world_from_sensor * platform_from_sensor^T.
 * All zeros (the default after ss_robot_initialise) means the axes coincide.
 */
ss_status ss_robot_set_mounting(ss_robot *robot, int platform, const ss_real rpy_deg[3]);

/**
 * Where the results of one frame go: caller-owned arrays, row-major.
 * "Bodies" are P1..Pn followed by G (n + 1 of them). Optional fields may be NULL.
 * In batch calls each pointer addresses frame 0 and advances by its own per-frame size.
 */
typedef struct {
    ss_real *joint_deg; /**< [n][2]: {theta_x, theta_y} of joints 1..n, degrees (required) */
    ss_real *twist_deg; /**< [n]: residual twist per joint, degrees (optional) */
    ss_real *xyz_mm;    /**< [n+1][3]: position of P1..Pn, G in P0, mm (optional) */
    ss_real *matrix;    /**< [n+1][9]: p0_from_body rotation of P1..Pn, G (optional) */
    ss_real *rpy_deg;   /**< [n+1][3]: ZYX Euler {roll, pitch, yaw} of P1..Pn, G in P0, degrees (optional) */
} ss_shape;

/**
 * Forward kinematics: joint angles to the poses of P1..Pn and G (Eqs. 5-7, 9).
 * @param joint_deg [n][2] {theta_x, theta_y} degrees. out->joint_deg, if not NULL and
 *                  not joint_deg itself, receives a copy; out->twist_deg, if not NULL, zeros.
 */
ss_status ss_forward(const ss_robot *robot, const ss_real *joint_deg, const ss_shape *out);

/**
 * The whole pipeline for one frame: n+1 sensor orientations (world_from_sensor of platforms
 * i = 0..n, corrected by the mounting of ss_robot_set_mounting) to
 * joint angles, residual twists and the poses of P1..Pn and G in P0.
 * @param euler_deg [n+1][3] WT901 {roll, pitch, yaw} of platforms P0..Pn, degrees.
 * @return SS_ERROR_NOT_FINITE if any input is NaN/inf (outputs then unspecified).
 */
ss_status ss_shape_from_euler(const ss_robot *robot, const ss_real *euler_deg, const ss_shape *out);

/** As ss_shape_from_euler with unit quaternions {w, x, y, z} [n+1][4] (normalised; see ss_matrix_from_quaternion). */
ss_status ss_shape_from_quaternion(const ss_robot *robot, const ss_real *wxyz, const ss_shape *out);

/** As ss_shape_from_euler with rotation matrices world_from_sensor [n+1][9]. */
ss_status ss_shape_from_matrix(const ss_robot *robot, const ss_real *world_from_sensor, const ss_shape *out);

/**
 * Batch versions over `frames` frames laid out one after the other
 * (euler_deg [frames][n+1][3], wxyz [frames][n+1][4], joint_deg [frames][n][2]).
 * A batch is faster per frame than a loop of single frames: the sensors of consecutive
 * frames share the vectorised loops (core/src/ss_pipeline.h).
 * They stop at the first frame that fails; *failed_frame (if not NULL) receives its index,
 * or `frames` when all succeed. Earlier frames are complete.
 */
ss_status ss_shape_from_euler_batch(const ss_robot *robot, size_t frames, const ss_real *euler_deg,
                                    const ss_shape *out, size_t *failed_frame);
ss_status ss_shape_from_quaternion_batch(const ss_robot *robot, size_t frames, const ss_real *wxyz,
                                         const ss_shape *out, size_t *failed_frame);
ss_status ss_forward_batch(const ss_robot *robot, size_t frames, const ss_real *joint_deg, const ss_shape *out,
                           size_t *failed_frame);
/** As ss_shape_from_euler_batch with rotation matrices world_from_sensor [frames][n+1][9]. */
ss_status ss_shape_from_matrix_batch(const ss_robot *robot, size_t frames, const ss_real *world_from_sensor,
                                     const ss_shape *out, size_t *failed_frame);

/**
 * The instruction set the pipeline runs with on this CPU: "avx512", "avx2" or "portable"
 * (plain C; always the case in the float build and off x86-64). Static string, never NULL.
 */
const char *ss_shape_simd(void);

#ifdef __cplusplus
}
#endif

#endif /* SS_SHAPE_H */
