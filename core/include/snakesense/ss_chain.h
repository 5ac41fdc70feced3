/**
 * @file ss_chain.h
 * @brief The chain estimator: all 2n joint angles of a frame from all n+1 sensor orientations at once.
 *
 * The direct pipeline (ss_shape.h) reads each joint from its two sensors alone, so every
 * sensor's heading error goes into the shape. This estimator fits the whole chain to all
 * sensors by weighted nonlinear least squares, using that a U-joint has two degrees of
 * freedom while a pair of sensors measures three, and that the WT901's tilt (0.05 deg) is
 * twenty times better than its heading (1 deg). The model, the residuals, the weights, the
 * robust loss, the Jacobian and every health figure are explained in docs/estimators.md.
 *
 * Unknowns: the base orientation world_from_P0 (3) and the 2n joint angles. The base is needed
 * because every sensor is absolute: the residual of sensor i compares its reading with
 * world_from_Pi = world_from_P0 * U_1 * ... * U_i. Each sensor's residual is split into tilt
 * (the measured vertical against the predicted one, 2 components, weighted by the tilt
 * accuracy) and heading (the rotation about the world vertical, weighted by the heading
 * accuracy, under a robust loss so that a magnetically disturbed sensor is down-weighted).
 * Levenberg-Marquardt with the analytic Jacobian, warm-started from the previous frame; the
 * normal equations are solved by a backward/forward recursion along the chain in O(n).
 *
 * Usage (like ss_shape.h; the state is caller-owned and carries the warm start):
 *     ss_chain chain;                                   // static or on the heap: ~44 kB (double, 64 modules)
 *     ss_chain_settings settings = ss_chain_settings_default;
 *     settings.joint_limit_deg = 90.0;                  // the robot file's joint_limit_deg
 *     ss_chain_initialise(&chain, &robot, &settings);   // robot must outlive chain
 *     ss_chain_health health;
 *     ss_chain_from_euler(&chain, &euler_deg[0][0], &shape, &health);   // every frame, in order
 */
#ifndef SS_CHAIN_H
#define SS_CHAIN_H

#include "ss_shape.h"
#include "ss_types.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Which sensors' headings (rotation about the world vertical) the fit uses. */
typedef enum {
    SS_CHAIN_HEADING_ALL = 0,  /**< every sensor's heading, under the robust loss */
    SS_CHAIN_HEADING_BASE = 1, /**< the base sensor's only (it fixes the chain's azimuth in the world; the shape in P0 is tilt-only) */
    SS_CHAIN_HEADING_NONE = 2  /**< none: magnetometer-free, the shape from tilt alone; the base azimuth is held */
} ss_chain_heading;

/** Robust loss on the heading residual s (in heading standard deviations), threshold k. */
typedef enum {
    SS_CHAIN_LOSS_CAUCHY = 0, /**< k^2 ln(1 + s^2/k^2): redescending, a gross outlier pulls with at most k/2 */
    SS_CHAIN_LOSS_HUBER = 1   /**< s^2 up to |s| = k, then 2k|s| - k^2: convex, an outlier pulls with k */
} ss_chain_loss;

/** Settings; start from ss_chain_settings_default. */
typedef struct {
    ss_real tilt_accuracy_deg;          /**< 1-sigma of a sensor's tilt (roll, pitch), deg, > 0; WT901: 0.05 */
    ss_real heading_accuracy_deg;       /**< 1-sigma of a sensor's heading (yaw), deg, > 0; WT901: 1.0 */
    ss_chain_heading heading;           /**< which headings are used */
    ss_chain_loss loss;                 /**< robust loss on the heading residuals */
    ss_real robust_threshold;           /**< k, in heading sigmas, > 0: where the loss departs from least squares; a sensor whose heading residual exceeds k * heading_accuracy_deg is reported distrusted */
    ss_real joint_limit_deg;            /**< |theta_x|, |theta_y| <= this, deg (the robot file's joint_limit_deg); 0: no limits */
    int max_iterations;                 /**< Levenberg-Marquardt linearisations per frame, >= 1 */
    ss_real step_tolerance_deg;         /**< converged when no unknown moves by more than this in an iteration, deg, > 0 */
    ss_real unobservable_elevation_deg; /**< a joint is reported heading-unobservable when its cross-piece normal is within this of the horizontal plane, deg, 0..90 */
    ss_real skew_frames;                /**< motion allowance, >= 0: the spread (1-sigma) of the sensors' sampling instants about the frame's, in frame periods; a sensor that turned by r since the previous frame gets skew_frames * r added (in quadrature) to its tilt and heading sigmas. Default 1/sqrt(12) = 0.289: unsynchronised sensors sampling once a frame at random phases; 0: sensors sampled at the same instant */
} ss_chain_settings;

/** WT901 accuracies, all headings under a Cauchy loss with k = 3, no joint limits, 10 iterations,
 * unsynchronised sensors (skew_frames 1/sqrt(12)). */
extern const ss_chain_settings ss_chain_settings_default;

/** What the estimator says about one frame (docs/estimators.md, "Health"). */
typedef struct {
    int iterations;          /**< linearisations used this frame, 1..max_iterations */
    int converged;           /**< 1: the last step was below step_tolerance_deg, or no step lowered the cost (a minimum to working precision); 0: max_iterations ran out */
    ss_real cost;            /**< final cost: half the sum of squared tilt residuals (in tilt sigmas) plus half the robust heading losses (in heading sigmas); dimensionless */
    int distrusted_count;    /**< number of sensors flagged in distrusted */
    int unobservable_count;  /**< number of joints flagged in unobservable */
    int at_limit_count;      /**< joint angles held at +-joint_limit_deg */
    int dropped_count;       /**< number of sensors flagged in dropped */
    unsigned char dropped[SS_MAX_MODULES + 1];      /**< per sensor P0..Pn: 1 when its residuals were left out (ss_chain_set_sensors_used: a missing or stale sensor); its residual fields are then 0 */
    unsigned char distrusted[SS_MAX_MODULES + 1];   /**< per sensor P0..Pn: 1 when its heading is used and |heading residual| > robust_threshold * its heading accuracy */
    unsigned char unobservable[SS_MAX_MODULES];     /**< per joint 1..n: 1 when normal_elevation_deg < unobservable_elevation_deg: its rotation about the vertical is seen by no tilt */
    ss_real heading_residual_deg[SS_MAX_MODULES + 1]; /**< per sensor: measured minus fitted heading (rotation about the world vertical), deg, [-180, 180]; reported for every sensor, used or not */
    ss_real tilt_residual_deg[SS_MAX_MODULES + 1];    /**< per sensor: angle between the measured and the fitted vertical, deg, >= 0 */
    ss_real tilt_sigma_deg[SS_MAX_MODULES + 1];       /**< per sensor: the tilt accuracy used this frame (its own and the motion allowance), deg; 0 when dropped */
    ss_real heading_sigma_deg[SS_MAX_MODULES + 1];    /**< per sensor: the heading accuracy used this frame, deg (distrusted beyond robust_threshold times this); 0 when dropped */
    ss_real normal_elevation_deg[SS_MAX_MODULES];     /**< per joint: elevation of its cross-piece normal above the horizontal plane, deg, 0..90 (90: upright) */
    ss_real world_from_p0[9];                         /**< the fitted base orientation (row-major); its azimuth is the magnetometers' (ALL), the base sensor's (BASE) or held (NONE) */
} ss_chain_health;

/**
 * The estimator's state: caller-owned, filled by ss_chain_initialise. Public fields may be read;
 * everything after `workspace` is scratch for one frame.
 */
typedef struct {
    const ss_robot *robot;         /**< the robot (not copied: it must outlive the estimator) */
    ss_chain_settings settings;    /**< as given to ss_chain_initialise */
    int started;                   /**< 0: the next frame starts cold from the direct solution (ss_shape.h); 1: warm, from the state below (the previous frame's result); 2: cold, from the state below (ss_chain_set_state) */
    ss_real world_from_p0[9];      /**< the current estimate of the base orientation, row-major */
    ss_real joint_deg[SS_MAX_MODULES][2]; /**< the current estimate, {theta_x, theta_y} deg */
    ss_real tilt_accuracy_deg[SS_MAX_MODULES + 1];    /**< per sensor P0..Pn, deg: the settings' unless ss_chain_set_sensor_accuracy changed it */
    ss_real heading_accuracy_deg[SS_MAX_MODULES + 1]; /**< per sensor P0..Pn, deg: likewise */
    unsigned char used[SS_MAX_MODULES + 1];           /**< per sensor: 1 its residuals are in the fit, 0 dropped (ss_chain_set_sensors_used) */
    ss_real previous[SS_MAX_MODULES + 1][9];          /**< per sensor: its last measured world_from_platform (the motion allowance) */
    unsigned char previous_valid[SS_MAX_MODULES + 1]; /**< per sensor: 1 once previous holds a measurement (0 after ss_chain_reset) */
    struct {                       /* workspace: one frame's scratch */
        int cold;                                /* 1 during a cold start's least-squares phase */
        ss_real sigma_rad[SS_MAX_MODULES + 1][2]; /* this frame's tilt and heading 1-sigma per sensor, rad */
        ss_real measured[SS_MAX_MODULES + 1][9]; /* world_from_platform from the sensors */
        struct {
            ss_real world_from_p0[9];
            ss_real joint_deg[SS_MAX_MODULES][2];
            ss_real platform[SS_MAX_MODULES + 1][9]; /* fitted world_from_platform */
            ss_real error[SS_MAX_MODULES + 1][9];    /* measured * fitted^T */
            ss_real heading_rad[SS_MAX_MODULES + 1];
            ss_real cost;
        } point[2];
        ss_real info[SS_MAX_MODULES + 1][9];   /* per sensor: Gauss-Newton information about its platform's rotation */
        ss_real gradient[SS_MAX_MODULES + 1][3];
        ss_real axis[SS_MAX_MODULES][6];       /* per joint: world directions of its x and y axes */
        ss_real gain[SS_MAX_MODULES][6];       /* recursion: A^T S */
        ss_real gain_rhs[SS_MAX_MODULES][2];   /* recursion: A^T s */
        ss_real gain_inverse[SS_MAX_MODULES][4]; /* recursion: (A^T S A + damping)^-1 */
    } workspace;
} ss_chain;

/**
 * Check the settings and prepare the estimator for `robot` (its lengths, joint order and sensor
 * mountings are used as they are at each call). The first frame starts from the direct solution.
 * @return SS_ERROR_ARGUMENT for NULL pointers or an unknown enum value; SS_ERROR_NOT_FINITE /
 *         SS_ERROR_RANGE for settings that are not finite or out of range (chain untouched).
 */
ss_status ss_chain_initialise(ss_chain *chain, const ss_robot *robot, const ss_chain_settings *settings);

/** Forget the warm start and the previous measurements: the next frame starts again from the direct
 * solution, without motion allowance. */
void ss_chain_reset(ss_chain *chain);

/**
 * Sensor `sensor`'s (0..n) own accuracies, deg, > 0, instead of the settings' (a sensor near a motor: a
 * worse heading). Its heading residual is then weighted by 1 / heading_accuracy_deg and it is distrusted
 * beyond robust_threshold * heading_accuracy_deg. Kept until changed (ss_chain_initialise resets them).
 * @return SS_ERROR_ARGUMENT (no chain or sensor out of range), SS_ERROR_NOT_FINITE, SS_ERROR_RANGE (<= 0).
 */
ss_status ss_chain_set_sensor_accuracy(ss_chain *chain, int sensor, ss_real tilt_accuracy_deg,
                                       ss_real heading_accuracy_deg);

/**
 * Which sensors the next frames use: used[i] == 0 drops sensor i (P0..Pn) from the fit, its tilt and
 * heading residuals weighted 0, its input not read (it may be NaN): a missing or stale sensor. The chain
 * then spans the gap with the U-joint model of its neighbours; what the dropped sensor alone saw is held
 * at the warm start (docs/estimators.md, "Missing and stale sensors"). NULL: every sensor (the default).
 * Kept until changed.
 * @return SS_ERROR_ARGUMENT for no chain, or when no sensor would be used (nothing changed).
 */
ss_status ss_chain_set_sensors_used(ss_chain *chain, const unsigned char *used);

/**
 * Set the starting point of the next frame: world_from_p0 (row-major rotation, re-orthonormalised)
 * and joint_deg [n][2] {theta_x, theta_y} degrees. The frame starts cold from there (a
 * least-squares phase with headings as good as tilt before the real weights; docs/estimators.md).
 * @return SS_ERROR_ARGUMENT / SS_ERROR_NOT_FINITE (state untouched).
 */
ss_status ss_chain_set_state(ss_chain *chain, const ss_real world_from_p0[9], const ss_real *joint_deg);

/**
 * One frame: n+1 sensor orientations (world_from_sensor of P0..Pn, corrected by the robot's
 * mountings as in ss_shape.h) to the fitted joint angles and, through ss_forward, the poses of
 * P1..Pn and G in P0 (out as in ss_shape.h; out->twist_deg, if given, gets zeros: the fit is an
 * exact U-joint chain). health may be NULL. Frames must come in time order: each starts from the
 * previous one's result. The input of a dropped sensor (ss_chain_set_sensors_used) is not read.
 * @param euler_deg [n+1][3] WT901 {roll, pitch, yaw}, degrees.
 * @return SS_ERROR_NOT_FINITE if an input is NaN/inf, SS_ERROR_NOT_UNIT for a quaternion that is
 *         not one; the state and out are then untouched.
 */
ss_status ss_chain_from_euler(ss_chain *chain, const ss_real *euler_deg, const ss_shape *out, ss_chain_health *health);

/** As ss_chain_from_euler with unit quaternions {w, x, y, z} [n+1][4]. */
ss_status ss_chain_from_quaternion(ss_chain *chain, const ss_real *wxyz, const ss_shape *out, ss_chain_health *health);

/** As ss_chain_from_euler with rotation matrices world_from_sensor [n+1][9]. */
ss_status ss_chain_from_matrix(ss_chain *chain, const ss_real *world_from_sensor, const ss_shape *out,
                               ss_chain_health *health);

/**
 * `frames` frames in order (each warm-started from the one before), laid out as in ss_shape.h's
 * batches; health, if not NULL, is an array of `frames`. Stops at the first bad frame
 * (*failed_frame = its index, or `frames`); earlier frames are complete.
 */
ss_status ss_chain_from_euler_batch(ss_chain *chain, size_t frames, const ss_real *euler_deg, const ss_shape *out,
                                    ss_chain_health *health, size_t *failed_frame);
ss_status ss_chain_from_quaternion_batch(ss_chain *chain, size_t frames, const ss_real *wxyz, const ss_shape *out,
                                         ss_chain_health *health, size_t *failed_frame);

/**
 * The model itself, for tests and tools: the residuals of a candidate (world_from_p0, joint_deg)
 * against sensor orientations world_from_platform [n+1][9] (mountings already undone), and
 * optionally their analytic Jacobian. No state is changed.
 * @param residual [n+1][3] per sensor: tilt x, tilt y (horizontal components of the measured
 *        vertical in the fitted frame, divided by the tilt accuracy in rad) and the heading residual
 *        divided by the heading accuracy (0 for a heading the settings do not use); before the
 *        robust loss.
 * @param jacobian NULL, or [3(n+1)][2n+3] row-major: d residual / d unknowns, the unknowns being
 *        a rotation vector (rad, world frame) applied on the left of world_from_p0, then
 *        theta_x, theta_y of joints 1..n in rad.
 */
ss_status ss_chain_residuals(const ss_chain *chain, const ss_real *world_from_platform, const ss_real world_from_p0[9],
                             const ss_real *joint_deg, ss_real *residual, ss_real *jacobian);

#ifdef __cplusplus
}
#endif

#endif /* SS_CHAIN_H */
