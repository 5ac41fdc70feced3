/*
 * Tests of the chain estimator (ss_chain.h), built twice: double (test_chain) and float
 * (test_chain_float). Inputs are made here from known configurations with the core's own
 * rotation helpers; the estimator is checked against the direct pipeline (ss_shape.h), its
 * analytic Jacobian against central differences of its residuals, its optimum against the
 * first-order condition, and its health flags against configurations built to trigger them.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "snakesense/snakesense.h"
#include "check.h"

#define MAXN SS_MAX_MODULES
#define PI_D 3.14159265358979323846

#ifdef SS_USE_FLOAT
#define TOL_MM 2e-2     /* float: both pipelines round at ~1e-7 of 500 mm */
#define TOL_JAC 2e-2    /* relative, central differences in float */
#define FD_STEP 1e-3
#else
#define TOL_MM 1e-6     /* the noise-free target */
#define TOL_JAC 1e-6
#define FD_STEP 1e-6
#endif

/* ------------------------------------------------------------------ deterministic noise */

static unsigned long long g_rng = 88172645463325252ULL;

static double uniform01(void) { /* xorshift64 */
    g_rng ^= g_rng << 13;
    g_rng ^= g_rng >> 7;
    g_rng ^= g_rng << 17;
    return (double)(g_rng >> 11) * (1.0 / 9007199254740992.0);
}

static double gaussian(void) {
    const double u = uniform01() + 1e-300, v = uniform01();
    return sqrt(-2.0 * log(u)) * cos(2.0 * PI_D * v);
}

/* ------------------------------------------------------------------ building inputs */

typedef struct {
    ss_robot robot;
    int n;
} fixture;

static void make_robot(fixture *f, int n, ss_joint_order order) {
    ss_robot_settings s = ss_robot_settings_default;
    s.modules = n;
    s.joint_order = order;
    s.tool_xyz_mm[2] = 40;
    ss_robot_initialise(&f->robot, &s);
    f->n = n;
}

/* World_from_Pi of a base orientation and joint angles. */
static void platforms(const fixture *f, const ss_real base[9], const ss_real *joint_deg, ss_real *w) {
    ss_real u[9];
    int j;
    memcpy(w, base, 9 * sizeof(ss_real));
    for (j = 0; j < f->n; ++j) {
        ss_matrix_from_joint(f->robot.joint_order, joint_deg[2 * j], joint_deg[2 * j + 1], u);
        ss_matrix_multiply(w + 9 * j, u, w + 9 * (j + 1));
    }
}

/* Left-multiply a matrix by Rz(deg): a heading error about the world vertical. */
static void turn_heading(ss_real *m, double deg) {
    ss_real rz[9], r[9], t[9];
    const ss_real rpy[3] = {0, 0, (ss_real)deg};
    ss_matrix_from_euler_deg(rpy, rz);
    memcpy(t, m, sizeof t);
    ss_matrix_multiply(rz, t, r);
    memcpy(m, r, sizeof r);
}

/* WT901-like errors on every sensor: tilt and heading noise and a per-sensor heading bias. */
static void add_noise(int sensors, ss_real *w, double tilt_deg, double heading_deg, const double *bias_deg) {
    int i;
    for (i = 0; i < sensors; ++i) {
        ss_real rpy[3], m[9];
        ss_euler_deg_from_matrix(w + 9 * i, rpy);
        rpy[0] += (ss_real)(tilt_deg * gaussian());
        rpy[1] += (ss_real)(tilt_deg * gaussian());
        rpy[2] += (ss_real)(heading_deg * gaussian() + (bias_deg ? bias_deg[i] : 0.0));
        ss_matrix_from_euler_deg(rpy, m);
        memcpy(w + 9 * i, m, sizeof m);
    }
}

typedef struct {
    ss_real joint[MAXN][2], twist[MAXN], xyz[MAXN + 1][3], matrix[MAXN + 1][9], rpy[MAXN + 1][3];
    ss_shape shape;
} result;

static void result_init(result *r) {
    r->shape.joint_deg = &r->joint[0][0];
    r->shape.twist_deg = r->twist;
    r->shape.xyz_mm = &r->xyz[0][0];
    r->shape.matrix = &r->matrix[0][0];
    r->shape.rpy_deg = &r->rpy[0][0];
}

static double max_xyz_difference(const result *a, const result *b, int n) {
    double worst = 0;
    int i, k;
    for (i = 0; i <= n; ++i)
        for (k = 0; k < 3; ++k) {
            const double d = fabs((double)a->xyz[i][k] - (double)b->xyz[i][k]);
            if (!(d <= worst)) worst = d; /* NaN counts */
        }
    return worst;
}

static void base_from_rpy(double roll, double pitch, double yaw, ss_real m[9]) {
    const ss_real rpy[3] = {(ss_real)roll, (ss_real)pitch, (ss_real)yaw};
    ss_matrix_from_euler_deg(rpy, m);
}

/* A smooth bend at time t: every joint a different sine, up to amplitude_deg. */
static void motion(int n, double t, double amplitude_deg, ss_real *joint_deg) {
    int j;
    for (j = 0; j < n; ++j) {
        joint_deg[2 * j] = (ss_real)(amplitude_deg * sin(0.7 * t + 0.9 * j));
        joint_deg[2 * j + 1] = (ss_real)(amplitude_deg * cos(0.45 * t + 1.3 * j + 0.4));
    }
}

static ss_chain g_chain; /* ~44 kB: not on the stack */

/* ------------------------------------------------------------------ tests */

/* Noise-free input, a moving robot, frames in order: the chain equals the direct pipeline. */
static void test_noise_free_equals_direct(ss_joint_order order, ss_chain_heading heading) {
    fixture f;
    ss_real base[9], joint[2 * MAXN], w[9 * (MAXN + 1)];
    result chain, direct;
    ss_chain_settings s = ss_chain_settings_default;
    ss_chain_health h;
    double worst = 0, worst_joint = 0;
    int frame, j, max_iter = 0, ok_status = 1, skipped = 0;
    make_robot(&f, 10, order);
    result_init(&chain);
    result_init(&direct);
    s.heading = heading;
    ss_chain_initialise(&g_chain, &f.robot, &s);
    base_from_rpy(1.5, -2.0, 35.0, base);
    for (frame = 0; frame < 200; ++frame) {
        motion(f.n, frame * 0.01 * 3.0, 35.0, joint);
        platforms(&f, base, joint, w);
        ok_status &= ss_chain_from_matrix(&g_chain, w, &chain.shape, &h) == SS_OK;
        ss_shape_from_matrix(&f.robot, w, &direct.shape);
        if (heading != SS_CHAIN_HEADING_ALL && h.unobservable_count > 0) { /* tilt-only and flagged: not held to it */
            ++skipped;
            continue;
        }
        if (max_xyz_difference(&chain, &direct, f.n) > worst) worst = max_xyz_difference(&chain, &direct, f.n);
        for (j = 0; j < 2 * f.n; ++j) {
            const double d = fabs((double)chain.joint[j / 2][j % 2] - (double)joint[j]);
            if (d > worst_joint) worst_joint = d;
        }
        if (frame > 0 && h.iterations > max_iter) max_iter = h.iterations;
    }
    check(ok_status, "noise-free (order %d, heading %d): every frame returns SS_OK", order, heading);
    check(skipped <= 100, "noise-free (order %d, heading %d): at most half the frames flagged unobservable (%d of 200)",
          order, heading, skipped);
    check(worst <= TOL_MM, "noise-free (order %d, heading %d): chain equals direct to %.3g mm (max %.3g mm)", order,
          heading, TOL_MM, worst);
    check(worst_joint <= 1e3 * TOL_MM, "noise-free (order %d, heading %d): joint angles equal the truth (max %.3g deg)",
          order, heading, worst_joint);
    check(max_iter <= 5, "noise-free warm start (order %d, heading %d): at most 5 iterations per frame (max %d)", order,
          heading, max_iter);
}

/* The analytic Jacobian of ss_chain_residuals against central differences of the residuals; with
 * `own_weights`, sensor 3 has its own accuracies and sensor 1 is dropped (its input NaN). */
static void test_jacobian(ss_joint_order order, ss_chain_heading heading, int own_weights) {
    enum { N = 6, ROWS = 3 * (N + 1), COLS = 2 * N + 3 };
    fixture f;
    ss_real base[9], joint[2 * N], meas[9 * (N + 1)];
    static ss_real jac[ROWS * COLS], rp[ROWS], rm[ROWS], r0[ROWS];
    ss_chain_settings s = ss_chain_settings_default;
    double worst = 0, scale = 0;
    int c, r, j;
    make_robot(&f, N, order);
    s.heading = heading;
    ss_chain_initialise(&g_chain, &f.robot, &s);
    base_from_rpy(20.0, -35.0, 120.0, base);
    for (j = 0; j < 2 * N; ++j) joint[j] = (ss_real)(60.0 * (uniform01() - 0.5));
    platforms(&f, base, joint, meas);
    add_noise(N + 1, meas, 1.0, 10.0, NULL); /* far from the fit: a large residual to differentiate */
    turn_heading(meas + 9 * 2, 40.0);
    if (own_weights) {
        const unsigned char used[N + 1] = {1, 0, 1, 1, 1, 1, 1};
        ss_chain_set_sensor_accuracy(&g_chain, 3, 0.2, 4.0);
        ss_chain_set_sensors_used(&g_chain, used);
        for (j = 0; j < 9; ++j) meas[9 + j] = (ss_real)NAN;
    }
    /* evaluate away from the measurements' own configuration */
    for (j = 0; j < 2 * N; ++j) joint[j] += (ss_real)(4.0 * (uniform01() - 0.5));
    check(ss_chain_residuals(&g_chain, meas, base, joint, r0, jac) == SS_OK, "residuals: SS_OK");
    if (own_weights) {
        int dropped_zero = r0[3] == 0 && r0[4] == 0 && r0[5] == 0;
        for (c = 0; c < COLS; ++c) dropped_zero &= jac[3 * COLS + c] == 0 && jac[4 * COLS + c] == 0 && jac[5 * COLS + c] == 0;
        check(dropped_zero, "jacobian (order %d, heading %d): a dropped sensor's residuals and rows are 0", order, heading);
    }
    for (c = 0; c < COLS; ++c) {
        ss_real bp[9], bm[9], jp[2 * N], jm[2 * N];
        memcpy(bp, base, sizeof bp);
        memcpy(bm, base, sizeof bm);
        memcpy(jp, joint, sizeof jp);
        memcpy(jm, joint, sizeof jm);
        if (c < 3) { /* rotation vector h e_c on the left of the base: one elementary rotation */
            const ss_real deg = (ss_real)(FD_STEP * 180.0 / PI_D);
            ss_real rpy[3] = {0, 0, 0}, rx[9];
            rpy[c] = deg; /* roll about x, pitch about y, yaw about z */
            ss_matrix_from_euler_deg(rpy, rx);
            ss_matrix_multiply(rx, base, bp);
            rpy[c] = -deg;
            ss_matrix_from_euler_deg(rpy, rx);
            ss_matrix_multiply(rx, base, bm);
        } else {
            jp[c - 3] += (ss_real)(FD_STEP * 180.0 / PI_D);
            jm[c - 3] -= (ss_real)(FD_STEP * 180.0 / PI_D);
        }
        ss_chain_residuals(&g_chain, meas, bp, jp, rp, NULL);
        ss_chain_residuals(&g_chain, meas, bm, jm, rm, NULL);
        for (r = 0; r < ROWS; ++r) {
            const double fd = ((double)rp[r] - (double)rm[r]) / (2.0 * FD_STEP);
            const double d = fabs(fd - (double)jac[r * COLS + c]);
            if (!(d <= worst)) worst = d;
            if (fabs(fd) > scale) scale = fabs(fd);
        }
    }
    check(scale > 1.0, "jacobian (order %d, heading %d, own weights %d): not trivially zero (largest entry %.3g)", order,
          heading, own_weights, scale);
    check(worst <= TOL_JAC * scale,
          "jacobian (order %d, heading %d, own weights %d): analytic equals central differences to %.3g (max %.3g of %.3g)",
          order, heading, own_weights, TOL_JAC, worst / scale, scale);
    {
        int zero_ok = 1;
        for (r = 0; r < ROWS; ++r) { /* sensor i does not depend on joints above it */
            const int sensor = r / 3;
            for (c = 3 + 2 * sensor; c < COLS; ++c) zero_ok &= jac[r * COLS + c] == 0;
        }
        check(zero_ok, "jacobian (order %d, heading %d): sensor i's rows are zero for joints above platform i", order,
              heading);
    }
}

/* One iteration's step equals the dense solution of the same (least-squares) normal equations. */
static void test_step_equals_dense(ss_chain_heading heading) {
    enum { N = 4, ROWS = 3 * (N + 1), COLS = 2 * N + 3 };
    fixture f;
    ss_real base[9], joint[2 * N], start[2 * N], w[9 * (N + 1)];
    static ss_real jac[ROWS * COLS], res[ROWS];
    double h[COLS * COLS], b[COLS], worst = 0;
    result out;
    ss_chain_settings s = ss_chain_settings_default;
    ss_chain_health health;
    int i, j, k;
    make_robot(&f, N, SS_JOINT_ORDER_YX);
    result_init(&out);
    s.max_iterations = 1;
    s.loss = SS_CHAIN_LOSS_HUBER;
    s.robust_threshold = 1e6; /* plain least squares: the Gauss-Newton model is J^T J */
    s.heading = heading;
    ss_chain_initialise(&g_chain, &f.robot, &s);
    base_from_rpy(10, -20, 30, base);
    motion(N, 2.0, 30.0, joint);
    platforms(&f, base, joint, w);
    add_noise(N + 1, w, 0.05, 1.0, NULL);
    for (j = 0; j < 2 * N; ++j) start[j] = joint[j] + (ss_real)(2.0 * ((j % 3) - 1));
    ss_chain_residuals(&g_chain, w, base, start, res, jac);
    for (i = 0; i < COLS; ++i) {
        b[i] = 0;
        for (k = 0; k < ROWS; ++k) b[i] -= (double)jac[k * COLS + i] * (double)res[k];
        for (j = 0; j < COLS; ++j) {
            h[i * COLS + j] = 0;
            for (k = 0; k < ROWS; ++k) h[i * COLS + j] += (double)jac[k * COLS + i] * (double)jac[k * COLS + j];
        }
    }
    if (heading == SS_CHAIN_HEADING_NONE) { /* the azimuth is held */
        for (j = 0; j < COLS; ++j) h[2 * COLS + j] = h[j * COLS + 2] = 0;
        h[2 * COLS + 2] = 1;
        b[2] = 0;
    }
    for (i = 0; i < COLS; ++i) /* Gaussian elimination (SPD: no pivoting needed) */
        for (k = i + 1; k < COLS; ++k) {
            const double factor = h[k * COLS + i] / h[i * COLS + i];
            for (j = i; j < COLS; ++j) h[k * COLS + j] -= factor * h[i * COLS + j];
            b[k] -= factor * b[i];
        }
    for (i = COLS - 1; i >= 0; --i) {
        double v = b[i];
        for (j = i + 1; j < COLS; ++j) v -= h[i * COLS + j] * b[j];
        b[i] = v / h[i * COLS + i];
    }
    ss_chain_set_state(&g_chain, base, start);
    g_chain.started = 1; /* warm: one plain iteration, no cold phase */
    ss_chain_from_matrix(&g_chain, w, &out.shape, &health);
    for (j = 0; j < 2 * N; ++j) {
        const double dense_deg = (double)start[j] + b[3 + j] * 180.0 / PI_D;
        const double d = fabs(dense_deg - (double)out.joint[j / 2][j % 2]);
        if (d > worst) worst = d;
    }
#ifdef SS_USE_FLOAT
    check(worst < 2e-2, "heading %d: one step equals the dense normal equations' (%.3g deg)", heading, worst);
#else
    check(worst < 1e-6, "heading %d: one step equals the dense normal equations' (%.3g deg)", heading, worst);
#endif
    check(health.iterations == 1, "heading %d: one iteration as asked (%d)", heading, health.iterations);
}

/* After convergence on noisy data the IRLS gradient J^T W r vanishes (the first-order condition). */
static void test_stationary(void) {
    enum { N = 8, ROWS = 3 * (N + 1), COLS = 2 * N + 3 };
    fixture f;
    ss_real base[9], joint[2 * N], meas[9 * (N + 1)], est[2 * N];
    static ss_real jac[ROWS * COLS], res[ROWS];
    double grad[COLS], worst = 0, scale = 0;
    double bias[N + 1];
    const double k = 3.0;
    result out;
    ss_chain_health h;
    ss_chain_settings s = ss_chain_settings_default;
    int i, j, r;
    make_robot(&f, N, SS_JOINT_ORDER_YX);
    result_init(&out);
    s.max_iterations = 50;
    ss_chain_initialise(&g_chain, &f.robot, &s);
    base_from_rpy(3.0, -10.0, 60.0, base);
    motion(N, 1.0, 30.0, joint);
    platforms(&f, base, joint, meas);
    for (i = 0; i <= N; ++i) bias[i] = 2.0 * (uniform01() - 0.5);
    add_noise(N + 1, meas, 0.05, 0.3, bias);
    turn_heading(meas + 9 * 5, 20.0);
    ss_chain_from_matrix(&g_chain, meas, &out.shape, &h);
    check(h.converged == 1, "stationary: converged (%d iterations)", h.iterations);
    for (j = 0; j < 2 * N; ++j) est[j] = out.joint[j / 2][j % 2];
    ss_chain_residuals(&g_chain, meas, h.world_from_p0, est, res, jac);
    for (j = 0; j < COLS; ++j) {
        grad[j] = 0;
        for (r = 0; r < ROWS; ++r) {
            const double s_r = res[r];
            const double wr = (r % 3 == 2) ? 1.0 / (1.0 + s_r * s_r / (k * k)) : 1.0; /* Cauchy IRLS weight */
            grad[j] += wr * (double)jac[r * COLS + j] * s_r;
            if (fabs((double)jac[r * COLS + j] * s_r) > scale) scale = fabs((double)jac[r * COLS + j] * s_r);
        }
        if (fabs(grad[j]) > worst) worst = fabs(grad[j]);
    }
#ifdef SS_USE_FLOAT
    check(worst <= 5e-2 * scale, "stationary: |J^T W r| %.3g is small against its terms %.3g", worst, scale);
#else
    check(worst <= 1e-6 * scale, "stationary: |J^T W r| %.3g is small against its terms %.3g", worst, scale);
#endif
}

/* From a cold start far away (identity base, straight joints) to the truth. */
static void test_cold_start(void) {
    fixture f;
    ss_real base[9], joint[2 * MAXN], w[9 * (MAXN + 1)], zero[2 * MAXN] = {0};
    const ss_real identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    result chain, direct;
    ss_chain_settings s = ss_chain_settings_default;
    ss_chain_health h;
    make_robot(&f, 10, SS_JOINT_ORDER_YX);
    result_init(&chain);
    result_init(&direct);
    s.max_iterations = 100;
    s.joint_limit_deg = 90;
    ss_chain_initialise(&g_chain, &f.robot, &s);
    base_from_rpy(10.0, -20.0, 30.0, base);
    motion(f.n, 2.0, 40.0, joint);
    platforms(&f, base, joint, w);
    ss_shape_from_matrix(&f.robot, w, &direct.shape);
    ss_chain_set_state(&g_chain, identity, zero);
    ss_chain_from_matrix(&g_chain, w, &chain.shape, &h);
    check(h.converged == 1, "cold start from identity and zeros: converged in %d iterations", h.iterations);
    check(max_xyz_difference(&chain, &direct, f.n) <= TOL_MM, "cold start: equals direct (%.3g mm)",
          max_xyz_difference(&chain, &direct, f.n));
    /* the default first frame starts from the direct solution of disturbed data and still finds the fit */
    s.max_iterations = ss_chain_settings_default.max_iterations;
    ss_chain_initialise(&g_chain, &f.robot, &s);
    turn_heading(w + 9 * 4, 25.0);
    ss_chain_from_matrix(&g_chain, w, &chain.shape, &h);
    check(h.converged == 1 && h.distrusted[4] == 1,
          "first frame of disturbed data: converged (%d iterations) with sensor 4 distrusted", h.iterations);
}

/* One sensor's heading disturbed by 20 deg: flagged, alone, and the shape barely moves. */
static void test_disturbed_flagged(void) {
    fixture f;
    ss_real base[9], joint[2 * MAXN], truth[9 * (MAXN + 1)], w[9 * (MAXN + 1)];
    result chain, direct, exact;
    ss_chain_settings s = ss_chain_settings_default;
    ss_chain_health h;
    double bias[MAXN + 1];
    int i, others = 0, loss;
    make_robot(&f, 10, SS_JOINT_ORDER_YX);
    result_init(&chain);
    result_init(&direct);
    result_init(&exact);
    base_from_rpy(1.5, -2.0, 35.0, base);
    motion(f.n, 4.0, 35.0, joint);
    platforms(&f, base, joint, truth);
    ss_forward(&f.robot, joint, &exact.shape);
    for (i = 0; i <= f.n; ++i) bias[i] = 2.0 * (uniform01() - 0.5);
    for (loss = 0; loss < 2; ++loss) {
        s.loss = loss == 0 ? SS_CHAIN_LOSS_CAUCHY : SS_CHAIN_LOSS_HUBER;
        ss_chain_initialise(&g_chain, &f.robot, &s);
        memcpy(w, truth, sizeof w);
        add_noise(f.n + 1, w, 0.05, 0.3, bias);
        ss_chain_from_matrix(&g_chain, w, &chain.shape, &h); /* an undisturbed frame first: the warm start */
        check(h.distrusted_count == 0, "loss %d: nothing distrusted without disturbance (%d)", loss, h.distrusted_count);
        turn_heading(w + 9 * 6, 20.0);
        ss_chain_from_matrix(&g_chain, w, &chain.shape, &h);
        ss_shape_from_matrix(&f.robot, w, &direct.shape);
        others = 0;
        for (i = 0; i <= f.n; ++i)
            if (i != 6) others += h.distrusted[i];
        check(h.distrusted[6] == 1 && others == 0 && h.distrusted_count == 1,
              "loss %d: exactly sensor 6 distrusted (flag %d, others %d; residual %.2f deg)", loss, h.distrusted[6],
              others, (double)h.heading_residual_deg[6]);
        check(fabs((double)h.heading_residual_deg[6] - 20.0) < 3.0, "loss %d: its heading residual is about the 20 deg added (%.2f)",
              loss, (double)h.heading_residual_deg[6]);
        check(max_xyz_difference(&chain, &exact, f.n) < 0.2 * max_xyz_difference(&direct, &exact, f.n),
              "loss %d: chain error %.3f mm is well below direct's %.3f mm", loss,
              max_xyz_difference(&chain, &exact, f.n), max_xyz_difference(&direct, &exact, f.n));
    }
}

/* Joint angles Ry(ty) Rx(tx) m = t' for the other solution of pointing the upper vertical (mirror). */
static void mirrored_joint(const ss_real lower[9], const ss_real upper[9], const ss_real truth[2], ss_real mirror[2]) {
    /* t: the vertical in the lower frame, m: in the upper frame */
    const double t[3] = {lower[6], lower[7], lower[8]}, m[3] = {upper[6], upper[7], upper[8]};
    const double r = sqrt(m[1] * m[1] + m[2] * m[2]), phi = atan2(m[2], m[1]);
    const double a = acos(t[1] / r);
    double tx1 = -phi + a, tx2 = -phi - a, tx, mx, mz, ty;
    const double truth_x = truth[0] * PI_D / 180.0;
    /* the root that is not the truth */
    tx = fabs(remainder(tx1 - truth_x, 2 * PI_D)) > fabs(remainder(tx2 - truth_x, 2 * PI_D)) ? tx1 : tx2;
    mx = m[0];
    mz = sin(tx) * m[1] + cos(tx) * m[2];
    ty = atan2(t[0], t[2]) - atan2(mx, mz);
    mirror[0] = (ss_real)(remainder(tx, 2 * PI_D) * 180.0 / PI_D);
    mirror[1] = (ss_real)(remainder(ty, 2 * PI_D) * 180.0 / PI_D);
}

/* Without headings the last joint has a mirrored exact solution; joint limits keep the fit off it. */
static void test_joint_limits(void) {
    fixture f;
    ss_real base[9], joint[2 * MAXN], w[9 * (MAXN + 1)], start[2 * MAXN], fitted[9 * (MAXN + 1)];
    result chain;
    ss_chain_settings s = ss_chain_settings_default;
    ss_chain_health h;
    int n, j;
    double err_x, err_y;
    make_robot(&f, 4, SS_JOINT_ORDER_YX);
    n = f.n;
    result_init(&chain);
    base_from_rpy(2.0, -3.0, 40.0, base);
    motion(n, 0.5, 30.0, joint);
    platforms(&f, base, joint, w);
    memcpy(start, joint, sizeof start);
    mirrored_joint(w + 9 * (n - 1), w + 9 * n, joint + 2 * (n - 1), start + 2 * (n - 1));
    platforms(&f, base, start, fitted);
    check(fabs((double)start[2 * n - 2]) > 90 || fabs((double)start[2 * n - 1]) > 90,
          "the mirror (%.1f, %.1f) is beyond 90 deg", (double)start[2 * n - 2], (double)start[2 * n - 1]);
    check(fabs((double)fitted[9 * n + 8] - (double)w[9 * n + 8]) < 1e-4 &&
              fabs((double)fitted[9 * n + 6] - (double)w[9 * n + 6]) < 1e-4,
          "the mirror tilts the last platform like the truth");
    s.heading = SS_CHAIN_HEADING_NONE;
    ss_chain_initialise(&g_chain, &f.robot, &s);
    ss_chain_set_state(&g_chain, base, start);
    g_chain.started = 1; /* as if the previous frame had ended there */
    ss_chain_from_matrix(&g_chain, w, &chain.shape, &h);
    err_x = fabs((double)chain.joint[n - 1][0] - (double)joint[2 * n - 2]);
    check(err_x > 30, "no limits, no headings: the fit stays on the mirror (theta_x off by %.1f deg)", err_x);
    s.joint_limit_deg = 90;
    s.max_iterations = 30;
    ss_chain_initialise(&g_chain, &f.robot, &s);
    ss_chain_set_state(&g_chain, base, start);
    g_chain.started = 1;
    ss_chain_from_matrix(&g_chain, w, &chain.shape, &h);
    err_x = fabs((double)chain.joint[n - 1][0] - (double)joint[2 * n - 2]);
    err_y = fabs((double)chain.joint[n - 1][1] - (double)joint[2 * n - 1]);
    check(err_x < 1e-3 && err_y < 1e-3, "90 deg limits: the fit leaves the mirror for the truth (off by %.3g, %.3g deg)",
          err_x, err_y);
    for (j = 0; j < 2 * n; ++j)
        check(fabs((double)chain.joint[j / 2][j % 2]) <= 90, "limits: joint %d axis %d within 90 deg", j / 2 + 1, j % 2);
    /* a truth beyond the limit: held at the limit and counted */
    joint[0] = 50;
    platforms(&f, base, joint, w);
    s.joint_limit_deg = 45;
    ss_chain_initialise(&g_chain, &f.robot, &s);
    ss_chain_from_matrix(&g_chain, w, &chain.shape, &h);
    check(fabs((double)chain.joint[0][0] - 45.0) < 1e-9 && h.at_limit_count == 1,
          "a 50 deg joint with 45 deg limits is held at 45 (%.3f) and counted (%d)", (double)chain.joint[0][0],
          h.at_limit_count);
}

/* A joint whose cross-piece normal is horizontal: reported, in every heading mode. */
static void test_unobservable(void) {
    fixture f;
    ss_real base[9], joint[12], w[9 * 7];
    const ss_real bend[6] = {30, 30, 30, -30, -30, -30};
    result chain;
    ss_chain_settings s = ss_chain_settings_default;
    ss_chain_health h;
    int j, mode, t;
    make_robot(&f, 6, SS_JOINT_ORDER_YX);
    result_init(&chain);
    base_from_rpy(0, 0, 20, base);
    for (j = 0; j < 6; ++j) {
        joint[2 * j] = 0;
        joint[2 * j + 1] = bend[j];
    }
    /* normals: W_(j-1) Ry(theta_y) z, elevations 60, 30, 0, 30, 60, 90 */
    platforms(&f, base, joint, w);
    for (mode = 0; mode < 3; ++mode) {
        int flags_ok = 1;
        s.heading = (ss_chain_heading)mode;
        ss_chain_initialise(&g_chain, &f.robot, &s);
        ss_chain_from_matrix(&g_chain, w, &chain.shape, &h);
        for (j = 0; j < 6; ++j) flags_ok &= h.unobservable[j] == (j == 2);
        check(flags_ok && h.unobservable_count == 1, "heading mode %d: joint 3 (and only it) unobservable (count %d)",
              mode, h.unobservable_count);
        check(fabs((double)h.normal_elevation_deg[2]) < 1e-3 && fabs((double)h.normal_elevation_deg[0] - 60) < 1e-3 &&
                  fabs((double)h.normal_elevation_deg[5] - 90) < 1e-2,
              "heading mode %d: normal elevations 0, 60, 90 where built (%.4f, %.4f, %.4f)", mode,
              (double)h.normal_elevation_deg[2], (double)h.normal_elevation_deg[0], (double)h.normal_elevation_deg[5]);
    }
    /* why it matters: without headings a turn of joint 3's upper part about the vertical is invisible */
    {
        enum { ROWS = 21, COLS = 15 };
        static ss_real jac[ROWS * COLS], res[ROWS];
        double worst = 0;
        /* the vertical written in joint 3's axes: z = c_x a_x + c_y a_y (both axes horizontal-spanning) */
        ss_real a_x[3], a_y[3];
        double cx, cy;
        s.heading = SS_CHAIN_HEADING_NONE;
        ss_chain_initialise(&g_chain, &f.robot, &s);
        ss_chain_residuals(&g_chain, w, base, joint, res, jac);
        for (t = 0; t < 3; ++t) {
            a_x[t] = w[9 * 3 + 3 * t];     /* upper platform's x (order yx) */
            a_y[t] = w[9 * 2 + 3 * t + 1]; /* lower platform's y */
        }
        cx = a_x[2];
        cy = a_y[2];
        for (t = 0; t < ROWS; ++t) {
            const double v = cx * (double)jac[t * COLS + 3 + 4] + cy * (double)jac[t * COLS + 3 + 5];
            if (fabs(v) > worst) worst = fabs(v);
        }
        check(fabs(cx * cx + cy * cy - 1.0) < 1e-3, "the vertical lies in joint 3's axis plane (%.4f)", cx * cx + cy * cy);
        check(worst < 1e-3 * 1146.0, "tilt-only: turning joint 3 about the vertical moves no residual (%.3g)", worst);
    }
}

/* A sensor's own accuracies: a 20 deg disturbance on a sensor given 10 deg is within its 3 sigma, not distrusted. */
static void test_sensor_accuracy(void) {
    fixture f;
    ss_real base[9], joint[2 * MAXN], w[9 * (MAXN + 1)];
    result out;
    ss_chain_settings s = ss_chain_settings_default;
    ss_chain_health h;
    make_robot(&f, 10, SS_JOINT_ORDER_YX);
    result_init(&out);
    base_from_rpy(1.5, -2.0, 35.0, base);
    motion(f.n, 4.0, 35.0, joint);
    platforms(&f, base, joint, w);
    turn_heading(w + 9 * 6, 20.0);
    ss_chain_initialise(&g_chain, &f.robot, &s);
    ss_chain_from_matrix(&g_chain, w, &out.shape, &h);
    check(h.distrusted[6] == 1 && h.distrusted_count == 1, "default accuracies: sensor 6 (20 deg off) distrusted");
    ss_chain_initialise(&g_chain, &f.robot, &s);
    check(ss_chain_set_sensor_accuracy(&g_chain, 6, 0.05, 10.0) == SS_OK, "set_sensor_accuracy: SS_OK");
    ss_chain_from_matrix(&g_chain, w, &out.shape, &h);
    check(h.distrusted[6] == 0 && h.distrusted_count == 0 && fabs((double)h.heading_residual_deg[6]) < 30.0,
          "sensor 6 given 10 deg: its %.1f deg residual is within 3 sigma, not distrusted",
          (double)h.heading_residual_deg[6]);
    check(g_chain.heading_accuracy_deg[6] == (ss_real)10.0 && g_chain.heading_accuracy_deg[5] == s.heading_accuracy_deg,
          "only sensor 6's accuracy changed");
    check(ss_chain_set_sensor_accuracy(&g_chain, 11, 0.05, 1.0) == SS_ERROR_ARGUMENT, "sensor 11 of 0..10: SS_ERROR_ARGUMENT");
    check(ss_chain_set_sensor_accuracy(&g_chain, -1, 0.05, 1.0) == SS_ERROR_ARGUMENT, "sensor -1: SS_ERROR_ARGUMENT");
    check(ss_chain_set_sensor_accuracy(&g_chain, 2, 0.0, 1.0) == SS_ERROR_RANGE, "tilt accuracy 0: SS_ERROR_RANGE");
    check(ss_chain_set_sensor_accuracy(&g_chain, 2, 0.05, (ss_real)NAN) == SS_ERROR_NOT_FINITE,
          "heading accuracy NaN: SS_ERROR_NOT_FINITE");
    check(ss_chain_set_sensor_accuracy(NULL, 2, 0.05, 1.0) == SS_ERROR_ARGUMENT, "no chain: SS_ERROR_ARGUMENT");
    ss_chain_initialise(&g_chain, &f.robot, &s);
    check(g_chain.heading_accuracy_deg[6] == s.heading_accuracy_deg, "initialise resets the sensors' accuracies");
}

/* The motion allowance: a sensor turning by r between frames gets skew_frames * r on its sigmas. */
static void test_motion_allowance(void) {
    fixture f;
    ss_real base[9], joint[2 * MAXN], w[9 * (MAXN + 1)];
    result out;
    ss_chain_settings s = ss_chain_settings_default;
    ss_chain_health h;
    const double turn_deg = 2.0, yaw_deg = 3.0; /* sensor 5 tilts about the world x by 2 deg and turns 3 deg about z */
    double tilt_want, heading_want;
    int i, own = 1;
    make_robot(&f, 6, SS_JOINT_ORDER_YX);
    result_init(&out);
    check(fabs((double)s.skew_frames - 1.0 / sqrt(12.0)) < 1e-6, "default skew_frames 1/sqrt(12)");
    ss_chain_initialise(&g_chain, &f.robot, &s);
    base_from_rpy(1.5, -2.0, 35.0, base);
    motion(f.n, 1.0, 20.0, joint);
    platforms(&f, base, joint, w);
    ss_chain_from_matrix(&g_chain, w, &out.shape, &h);
    for (i = 0; i <= f.n; ++i)
        own &= fabs((double)h.tilt_sigma_deg[i] - 0.05) < 1e-6 && fabs((double)h.heading_sigma_deg[i] - 1.0) < 1e-5;
    check(own, "first frame: every sensor's own accuracies (nothing to compare with)");
    {
        ss_real rx[9], rz[9], t[9], m[9];
        const ss_real rpy_x[3] = {(ss_real)turn_deg, 0, 0}, rpy_z[3] = {0, 0, (ss_real)yaw_deg};
        ss_matrix_from_euler_deg(rpy_x, rx);
        ss_matrix_from_euler_deg(rpy_z, rz);
        ss_matrix_multiply(rz, rx, t);
        ss_matrix_multiply(t, w + 9 * 5, m);
        memcpy(w + 9 * 5, m, sizeof m);
    }
    ss_chain_from_matrix(&g_chain, w, &out.shape, &h);
    tilt_want = sqrt(0.05 * 0.05 + pow(s.skew_frames * sin(turn_deg * PI_D / 180.0) * 180.0 / PI_D, 2));
    heading_want = sqrt(1.0 + pow(s.skew_frames * yaw_deg, 2));
    check(fabs((double)h.tilt_sigma_deg[5] - tilt_want) < 0.02 * tilt_want,
          "sensor 5 tilted 2 deg in a frame: tilt sigma %.4f deg (about %.4f)", (double)h.tilt_sigma_deg[5], tilt_want);
    check(fabs((double)h.heading_sigma_deg[5] - heading_want) < 0.02 * heading_want,
          "and turned 3 deg: heading sigma %.4f deg (about %.4f)", (double)h.heading_sigma_deg[5], heading_want);
    check(fabs((double)h.tilt_sigma_deg[4] - 0.05) < 1e-6, "a still sensor keeps its own tilt accuracy");
    s.skew_frames = 0;
    ss_chain_initialise(&g_chain, &f.robot, &s);
    ss_chain_from_matrix(&g_chain, w, &out.shape, &h);
    platforms(&f, base, joint, w);
    ss_chain_from_matrix(&g_chain, w, &out.shape, &h);
    check(fabs((double)h.tilt_sigma_deg[5] - 0.05) < 1e-6, "skew_frames 0: no allowance");
    s.skew_frames = -0.1;
    check(ss_chain_initialise(&g_chain, &f.robot, &s) == SS_ERROR_RANGE, "negative skew_frames: SS_ERROR_RANGE");
}

/* Dropped sensors (missing or stale): NaN input not read, the gap spanned by the chain, joint n held without Pn. */
static void test_dropped_sensors(void) {
    enum { T = 120, DROP_FROM = 40, DROP_TO = 80 };
    fixture f;
    ss_real base[9], joint[2 * MAXN], truth[9 * (MAXN + 1)], w[9 * (MAXN + 1)], stale[9 * (MAXN + 1)];
    ss_real held[2] = {0, 0};
    unsigned char used[MAXN + 1];
    result chain, direct, exact;
    ss_chain_settings s = ss_chain_settings_default;
    ss_chain_health h;
    double chain_worst = 0, direct_worst = 0;
    int t, i, ok = 1, flags_ok = 1, held_ok = 1;
    make_robot(&f, 10, SS_JOINT_ORDER_YX);
    result_init(&chain);
    result_init(&direct);
    result_init(&exact);
    base_from_rpy(1.5, -2.0, 35.0, base);
    s.joint_limit_deg = 90;
    ss_chain_initialise(&g_chain, &f.robot, &s);
    for (t = 0; t < T; ++t) {
        const int dropping = t >= DROP_FROM && t < DROP_TO;
        motion(f.n, 0.02 * t, 35.0, joint);
        platforms(&f, base, joint, truth);
        ss_forward(&f.robot, joint, &exact.shape);
        memcpy(w, truth, sizeof w);
        add_noise(f.n + 1, w, 0.05, 0.3, NULL);
        if (t == DROP_FROM - 1) memcpy(stale, w, sizeof stale);
        for (i = 0; i <= f.n; ++i) used[i] = 1;
        if (dropping) { /* sensor 4 gone (NaN), sensor 10 (the top) stale */
            used[4] = used[10] = 0;
            for (i = 0; i < 9; ++i) w[9 * 4 + i] = (ss_real)NAN;
            memcpy(w + 9 * 10, stale + 9 * 10, 9 * sizeof(ss_real));
        }
        ok &= ss_chain_set_sensors_used(&g_chain, used) == SS_OK;
        ok &= ss_chain_from_matrix(&g_chain, w, &chain.shape, &h) == SS_OK;
        flags_ok &= h.dropped_count == (dropping ? 2 : 0) && h.dropped[4] == dropping && h.dropped[10] == dropping &&
                    h.distrusted_count == 0;
        if (t == DROP_FROM - 1) memcpy(held, chain.joint[9], sizeof held);
        if (dropping) {
            double d;
            held_ok &= chain.joint[9][0] == held[0] && chain.joint[9][1] == held[1];
            /* direct can only use the last (stale) angles of both sensors */
            memcpy(w + 9 * 4, stale + 9 * 4, 9 * sizeof(ss_real));
            ss_shape_from_matrix(&f.robot, w, &direct.shape);
            for (i = 0; i < 3; ++i) { /* P9, below the stale top sensor */
                d = fabs((double)chain.xyz[8][i] - (double)exact.xyz[8][i]);
                if (d > chain_worst) chain_worst = d;
                d = fabs((double)direct.xyz[8][i] - (double)exact.xyz[8][i]);
                if (d > direct_worst) direct_worst = d;
            }
        }
    }
    check(ok, "dropped sensors: every call SS_OK (NaN in a dropped sensor is not read)");
    check(flags_ok, "dropped sensors: exactly sensors 4 and 10 reported dropped while dropped, none distrusted");
    check(held_ok, "dropped top sensor: joint 10 held at its last value (%.3f, %.3f deg)", (double)held[0], (double)held[1]);
#ifdef SS_USE_FLOAT /* what no sensor sees is held by the damping alone: rounding moves it more in float
                      (a random walk over the 40 frames; 0.50 x direct measured since the solver stops
                      at a rounding-level step instead of retrying it with ever larger damping) */
    check(chain_worst < 0.6 * direct_worst, "sensor 4 dropped: P9 within %.3f mm, direct on the stale angles %.3f mm",
          chain_worst, direct_worst);
#else
    check(chain_worst < 0.2 * direct_worst, "sensor 4 dropped: P9 within %.3f mm, direct on the stale angles %.3f mm",
          chain_worst, direct_worst);
#endif
    check(chain.joint[9][0] != held[0], "after the drop the top joint follows its sensor again");
    for (i = 0; i <= f.n; ++i) used[i] = 0;
    check(ss_chain_set_sensors_used(&g_chain, used) == SS_ERROR_ARGUMENT && g_chain.used[0] == 1,
          "no sensor used: SS_ERROR_ARGUMENT, nothing changed");
    check(ss_chain_set_sensors_used(NULL, NULL) == SS_ERROR_ARGUMENT, "no chain: SS_ERROR_ARGUMENT");
    { /* the base sensor dropped from the first frame on: a cold start from the state still fits */
        double worst = 0;
        for (i = 0; i <= f.n; ++i) used[i] = i != 0;
        ss_chain_initialise(&g_chain, &f.robot, &s);
        ss_chain_set_sensors_used(&g_chain, used);
        motion(f.n, 1.0, 35.0, joint);
        platforms(&f, base, joint, truth);
        ss_forward(&f.robot, joint, &exact.shape);
        memcpy(w, truth, sizeof w);
        for (i = 0; i < 9; ++i) w[i] = (ss_real)NAN;
        ss_chain_set_state(&g_chain, base, joint); /* the joints known, the base guessed right */
        check(ss_chain_from_matrix(&g_chain, w, &chain.shape, &h) == SS_OK && h.dropped[0] == 1,
              "base sensor dropped: SS_OK, reported");
        for (i = 0; i < 3; ++i)
            if (fabs((double)chain.xyz[f.n][i] - (double)exact.xyz[f.n][i]) > worst)
                worst = fabs((double)chain.xyz[f.n][i] - (double)exact.xyz[f.n][i]);
        check(worst <= 1e3 * TOL_MM, "base sensor dropped, noise-free: G exact (%.3g mm)", worst);
    }
}

/* Euler and quaternion inputs, the batch, bad input and bad settings. */
static void test_inputs_and_errors(void) {
    enum { N = 5, T = 20 };
    fixture f;
    ss_real base[9], joint[2 * N], w[9 * (N + 1)];
    static ss_real euler[T][N + 1][3], quat[T][N + 1][4];
    static ss_real batch_joint[T][N][2], batch_xyz[T][N + 1][3];
    static ss_chain_health batch_health[T];
    result one;
    ss_chain_settings s = ss_chain_settings_default;
    ss_chain_health h;
    ss_shape batch_shape = {&batch_joint[0][0][0], NULL, &batch_xyz[0][0][0], NULL, NULL};
    size_t failed = 99;
    double worst = 0, worst_q = 0;
    int t, i, k;
    make_robot(&f, N, SS_JOINT_ORDER_XY);
    result_init(&one);
    base_from_rpy(5, 10, -70, base);
    for (t = 0; t < T; ++t) {
        motion(N, 0.05 * t, 30, joint);
        platforms(&f, base, joint, w);
        add_noise(N + 1, w, 0.05, 1.0, NULL);
        for (i = 0; i <= N; ++i) {
            ss_euler_deg_from_matrix(w + 9 * i, euler[t][i]);
            ss_quaternion_from_matrix(w + 9 * i, quat[t][i]);
        }
    }
    ss_chain_initialise(&g_chain, &f.robot, &s);
    check(ss_chain_from_euler_batch(&g_chain, T, &euler[0][0][0], &batch_shape, batch_health, &failed) == SS_OK &&
              failed == T,
          "euler batch: SS_OK, failed_frame = frames");
    ss_chain_initialise(&g_chain, &f.robot, &s);
    for (t = 0; t < T; ++t) {
        ss_chain_from_euler(&g_chain, &euler[t][0][0], &one.shape, &h);
        for (i = 0; i <= N; ++i)
            for (k = 0; k < 3; ++k) {
                const double d = fabs((double)one.xyz[i][k] - (double)batch_xyz[t][i][k]);
                if (d > worst) worst = d;
            }
        if (h.iterations != batch_health[t].iterations) worst = 1e9;
    }
    check(worst == 0, "the batch equals frame-by-frame calls exactly (%.3g)", worst);
    ss_chain_initialise(&g_chain, &f.robot, &s);
    check(ss_chain_from_quaternion_batch(&g_chain, T, &quat[0][0][0], &batch_shape, NULL, NULL) == SS_OK,
          "quaternion batch: SS_OK without health");
    ss_chain_initialise(&g_chain, &f.robot, &s);
    for (t = 0; t < T; ++t) ss_chain_from_euler(&g_chain, &euler[t][0][0], &one.shape, NULL);
    for (i = 0; i <= N; ++i)
        for (k = 0; k < 3; ++k) {
            const double d = fabs((double)one.xyz[i][k] - (double)batch_xyz[T - 1][i][k]);
            if (d > worst_q) worst_q = d;
        }
    check(worst_q < 1e3 * TOL_MM, "quaternion and euler inputs agree (%.3g mm)", worst_q);
    {   /* NaN: an error, nothing changed */
        ss_real saved[N][2];
        memcpy(saved, g_chain.joint_deg, sizeof saved);
        euler[3][2][1] = (ss_real)NAN;
        check(ss_chain_from_euler(&g_chain, &euler[3][0][0], &one.shape, &h) == SS_ERROR_NOT_FINITE,
              "NaN input: SS_ERROR_NOT_FINITE");
        check(memcmp(saved, g_chain.joint_deg, sizeof saved) == 0, "NaN input: the state is untouched");
        ss_chain_initialise(&g_chain, &f.robot, &s);
        check(ss_chain_from_euler_batch(&g_chain, T, &euler[0][0][0], &batch_shape, NULL, &failed) ==
                      SS_ERROR_NOT_FINITE && failed == 3,
              "batch with a NaN in frame 3: fails there (%zu)", failed);
        quat[0][1][0] = 5;
        check(ss_chain_from_quaternion(&g_chain, &quat[0][0][0], &one.shape, NULL) == SS_ERROR_NOT_UNIT,
              "a quaternion of norm 5: SS_ERROR_NOT_UNIT");
    }
    {
        ss_chain_settings bad = s;
        bad.tilt_accuracy_deg = 0;
        check(ss_chain_initialise(&g_chain, &f.robot, &bad) == SS_ERROR_RANGE, "tilt accuracy 0: SS_ERROR_RANGE");
        bad = s;
        bad.heading_accuracy_deg = (ss_real)NAN;
        check(ss_chain_initialise(&g_chain, &f.robot, &bad) == SS_ERROR_NOT_FINITE, "heading accuracy NaN: SS_ERROR_NOT_FINITE");
        bad = s;
        bad.heading = (ss_chain_heading)7;
        check(ss_chain_initialise(&g_chain, &f.robot, &bad) == SS_ERROR_ARGUMENT, "unknown heading mode: SS_ERROR_ARGUMENT");
        bad = s;
        bad.max_iterations = 0;
        check(ss_chain_initialise(&g_chain, &f.robot, &bad) == SS_ERROR_RANGE, "0 iterations: SS_ERROR_RANGE");
        bad = s;
        bad.unobservable_elevation_deg = 95;
        check(ss_chain_initialise(&g_chain, &f.robot, &bad) == SS_ERROR_RANGE, "elevation 95: SS_ERROR_RANGE");
        check(ss_chain_initialise(&g_chain, NULL, &s) == SS_ERROR_ARGUMENT, "NULL robot: SS_ERROR_ARGUMENT");
        check(ss_chain_from_euler(NULL, &euler[0][0][0], &one.shape, NULL) == SS_ERROR_ARGUMENT, "NULL chain: SS_ERROR_ARGUMENT");
    }
    {   /* garbage orientations never crash and give finite output */
        ss_real junk[9 * (N + 1)];
        int finite = 1;
        ss_chain_initialise(&g_chain, &f.robot, &s);
        for (t = 0; t < 50; ++t) {
            for (i = 0; i <= N; ++i) {
                ss_real rpy[3] = {(ss_real)(360 * uniform01() - 180), (ss_real)(180 * uniform01() - 90),
                                  (ss_real)(360 * uniform01() - 180)};
                ss_matrix_from_euler_deg(rpy, junk + 9 * i);
            }
            ss_chain_from_matrix(&g_chain, junk, &one.shape, &h);
            for (i = 0; i <= N; ++i)
                for (k = 0; k < 3; ++k) finite &= isfinite((double)one.xyz[i][k]);
            finite &= isfinite((double)h.cost);
        }
        check(finite, "random orientations: every output finite");
    }
}

int main(void) {
    test_noise_free_equals_direct(SS_JOINT_ORDER_YX, SS_CHAIN_HEADING_ALL);
    test_noise_free_equals_direct(SS_JOINT_ORDER_XY, SS_CHAIN_HEADING_ALL);
    test_noise_free_equals_direct(SS_JOINT_ORDER_YX, SS_CHAIN_HEADING_NONE);
    test_noise_free_equals_direct(SS_JOINT_ORDER_XY, SS_CHAIN_HEADING_BASE);
    test_jacobian(SS_JOINT_ORDER_YX, SS_CHAIN_HEADING_ALL, 0);
    test_jacobian(SS_JOINT_ORDER_XY, SS_CHAIN_HEADING_ALL, 0);
    test_jacobian(SS_JOINT_ORDER_YX, SS_CHAIN_HEADING_BASE, 0);
    test_jacobian(SS_JOINT_ORDER_XY, SS_CHAIN_HEADING_ALL, 1);
    test_step_equals_dense(SS_CHAIN_HEADING_ALL);
    test_step_equals_dense(SS_CHAIN_HEADING_NONE);
    test_stationary();
    test_cold_start();
    test_disturbed_flagged();
    test_joint_limits();
    test_unobservable();
    test_sensor_accuracy();
    test_motion_allowance();
    test_dropped_sensors();
    test_inputs_and_errors();
    return check_summary();
}
