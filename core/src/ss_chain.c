/*
 * The chain estimator (ss_chain.h; the model and its derivation: docs/estimators.md).
 *
 * Notation: W_i = world_from_Pi fitted, M_i measured, E_i = M_i W_i^T (the error rotation,
 * world frame: M_i = E_i W_i). Unknowns are perturbed as W_0 <- exp([d]x) W_0 and
 * theta <- theta + e, which turns every platform by the world rotation vector
 * w_i = d + sum_{j <= i} A_j e_j, A_j = [a_x a_y] the joint's axes in the world.
 */
#include "snakesense/ss_chain.h"

#include <string.h>

#include "snakesense/ss_joint.h"
#include "snakesense/ss_rotation.h"
#include "ss_math.h"

#ifdef SS_USE_FLOAT
#define DEFAULT_STEP_TOLERANCE_DEG 1e-4f
#define TINY 1e-30f
#define SS_LOG logf
#else
#define DEFAULT_STEP_TOLERANCE_DEG 1e-7
#define TINY 1e-300
#define SS_LOG log
#endif

const ss_chain_settings ss_chain_settings_default = {
    SS_C(0.05),           SS_C(1.0), SS_CHAIN_HEADING_ALL, SS_CHAIN_LOSS_CAUCHY, SS_C(3.0), SS_C(0.0), 10,
    DEFAULT_STEP_TOLERANCE_DEG, SS_C(10.0), SS_C(0.2886751345948129) /* 1/sqrt(12) */};

/* Levenberg-Marquardt: damping lambda * (diag(H) + floor), lambda starting here each frame. */
#define LAMBDA_START SS_C(1e-9)
#define LAMBDA_MIN SS_C(1e-12)
#define LAMBDA_MAX SS_C(1e8)
/* damping at or below which a step is the Gauss-Newton step to within about 1 % */
#define LAMBDA_SMALL SS_C(1e-2)
/* Damping factor that holds an angle at its limit (an active bound). */
#ifdef SS_USE_FLOAT
#define FIXED 1e12f
#else
#define FIXED 1e20
#endif

#define LOSS_QUADRATIC 2 /* the cold phase's loss (not in ss_chain_loss) */

typedef struct {
    const ss_real (*sigma_rad)[2]; /* per sensor: tilt and heading 1-sigma, rad (motion allowance included) */
    ss_real k;              /* robust threshold, heading sigmas */
    ss_real damping_floor;  /* added to diag(H) in the damping, rad^-2 */
    int loss;               /* ss_chain_loss or LOSS_QUADRATIC */
    int cold;               /* the cold phase (below) */
    ss_chain_heading heading;
} weights;

/* The weights of the current phase: the settings', or in the cold phase (a start that is not a
 * previous frame's result) every heading as good as the tilt under least squares, whose single
 * basin leads from a rough start to the neighbourhood of the fit (docs/estimators.md, "Cold start"). */
static weights weights_of(const ss_chain *chain) {
    const ss_chain_settings *s = &chain->settings;
    const ss_real heading_weight = SS_C(1.0) / (s->heading_accuracy_deg * SS_RAD_FROM_DEG);
    weights w;
    w.sigma_rad = (const ss_real(*)[2])chain->workspace.sigma_rad;
    w.k = s->robust_threshold;
    w.damping_floor = heading_weight * heading_weight;
    w.loss = (int)s->loss;
    w.heading = s->heading;
    w.cold = chain->workspace.cold;
    if (w.cold) {
        w.loss = LOSS_QUADRATIC;
        w.heading = SS_CHAIN_HEADING_ALL;
    }
    return w;
}

/* Sensor i's weights in the current phase, 1/sigma in rad^-1: its tilt's and its heading's, the heading's
 * 0 when the phase does not use it, both 0 for a dropped sensor (ss_chain_set_sensors_used). */
static void sensor_weights(const ss_chain *chain, const weights *w, int i, ss_real *tilt, ss_real *heading) {
    if (!chain->used[i]) {
        *tilt = *heading = SS_C(0.0);
        return;
    }
    *tilt = SS_C(1.0) / w->sigma_rad[i][0];
    if (w->heading == SS_CHAIN_HEADING_ALL || (w->heading == SS_CHAIN_HEADING_BASE && i == 0))
        *heading = w->cold ? *tilt : SS_C(1.0) / w->sigma_rad[i][1];
    else
        *heading = SS_C(0.0);
}

/* Whether any heading is in the fit this phase (else the base azimuth is a gauge freedom, held). */
static int any_heading(const ss_chain *chain, const weights *w) {
    int i;
    for (i = 0; i <= chain->robot->modules; ++i) {
        ss_real tilt, heading;
        sensor_weights(chain, w, i, &tilt, &heading);
        if (heading > SS_C(0.0)) return 1;
    }
    return 0;
}

/* rho(s) (~ s^2 near 0) and the IRLS weight rho'(s) / (2 s). */
static ss_real robust_rho(int loss, ss_real k, ss_real s) {
    const ss_real a = SS_FABS(s);
    if (loss == LOSS_QUADRATIC) return s * s;
    if (loss == SS_CHAIN_LOSS_HUBER) return a <= k ? s * s : SS_C(2.0) * k * a - k * k;
    return k * k * SS_LOG(SS_C(1.0) + (s * s) / (k * k));
}

static ss_real robust_weight(int loss, ss_real k, ss_real s) {
    const ss_real a = SS_FABS(s);
    if (loss == LOSS_QUADRATIC) return SS_C(1.0);
    if (loss == SS_CHAIN_LOSS_HUBER) return a <= k ? SS_C(1.0) : k / a;
    return SS_C(1.0) / (SS_C(1.0) + (s * s) / (k * k));
}

/* The curvature weight of the Gauss-Newton model: rho''(s) / 2 where that is at least half the IRLS
 * weight (the loss's exact second derivative: Newton's rate instead of IRLS's linear one on the
 * heading-borne directions, for inliers), else the IRLS weight itself (rho'' turns negative past k for
 * Cauchy, 0 for Huber): its quadratic lies above the loss (majorise-minimise), so a step that a
 * heading alone decides lands on its minimum instead of overshooting to the mirror residual; the
 * model stays positive definite and the gradient is exact either way. */
static ss_real robust_curvature(int loss, ss_real k, ss_real s) {
    const ss_real w = robust_weight(loss, k, s);
    ss_real c;
    if (loss == LOSS_QUADRATIC) return SS_C(1.0);
    if (loss == SS_CHAIN_LOSS_HUBER) {
        c = SS_FABS(s) <= k ? SS_C(1.0) : SS_C(0.0);
    } else {
        const ss_real u = (s * s) / (k * k);
        c = (SS_C(1.0) - u) / ((SS_C(1.0) + u) * (SS_C(1.0) + u));
    }
    return c >= SS_C(0.5) * w ? c : w;
}

/* ---- small linear algebra ---- */

static void column(const ss_real m[9], int c, ss_real v[3]) {
    v[0] = m[c];
    v[1] = m[3 + c];
    v[2] = m[6 + c];
}

static ss_real dot3(const ss_real a[3], const ss_real b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* r = exp([v]x) (Rodrigues), v in rad. */
static void rotation_from_vector(const ss_real v[3], ss_real r[9]) {
    const ss_real t2 = dot3(v, v);
    ss_real a, b;
    if (t2 < SS_C(1e-8)) { /* series: sin t / t, (1 - cos t) / t^2 */
        a = SS_C(1.0) - t2 / SS_C(6.0);
        b = SS_C(0.5) - t2 / SS_C(24.0);
    } else {
        const ss_real t = SS_SQRT(t2);
        a = SS_SIN(t) / t;
        b = (SS_C(1.0) - SS_COS(t)) / t2;
    }
    r[0] = SS_C(1.0) - b * (v[1] * v[1] + v[2] * v[2]);
    r[4] = SS_C(1.0) - b * (v[0] * v[0] + v[2] * v[2]);
    r[8] = SS_C(1.0) - b * (v[0] * v[0] + v[1] * v[1]);
    r[1] = b * v[0] * v[1] - a * v[2];
    r[3] = b * v[0] * v[1] + a * v[2];
    r[2] = b * v[0] * v[2] + a * v[1];
    r[6] = b * v[0] * v[2] - a * v[1];
    r[5] = b * v[1] * v[2] - a * v[0];
    r[7] = b * v[1] * v[2] + a * v[0];
}

/* Nearest rotation to an almost-orthonormal m, in place (Gram-Schmidt on the rows). */
static void orthonormalise(ss_real m[9]) {
    ss_real *x = m, *y = m + 3, *z = m + 6, n, d;
    n = SS_SQRT(dot3(x, x));
    x[0] /= n; x[1] /= n; x[2] /= n;
    d = dot3(x, y);
    y[0] -= d * x[0]; y[1] -= d * x[1]; y[2] -= d * x[2];
    n = SS_SQRT(dot3(y, y));
    y[0] /= n; y[1] /= n; y[2] /= n;
    z[0] = x[1] * y[2] - x[2] * y[1];
    z[1] = x[2] * y[0] - x[0] * y[2];
    z[2] = x[0] * y[1] - x[1] * y[0];
}

/* Solve the symmetric positive definite 3x3 (or, with dim 2, its top-left 2x2) h x = b by Cholesky.
 * Returns 0 if h is not positive definite. */
static int solve_spd(const ss_real h[9], const ss_real b[3], int dim, ss_real x[3]) {
    ss_real l00, l10, l11, l20 = 0, l21 = 0, l22 = 0, y0, y1, y2 = 0, t;
    if (!(h[0] > SS_C(0.0))) return 0;
    l00 = SS_SQRT(h[0]);
    l10 = h[3] / l00;
    t = h[4] - l10 * l10;
    if (!(t > SS_C(0.0))) return 0;
    l11 = SS_SQRT(t);
    if (dim == 3) {
        l20 = h[6] / l00;
        l21 = (h[7] - l20 * l10) / l11;
        t = h[8] - l20 * l20 - l21 * l21;
        if (!(t > SS_C(0.0))) return 0;
        l22 = SS_SQRT(t);
    }
    y0 = b[0] / l00;
    y1 = (b[1] - l10 * y0) / l11;
    if (dim == 3) {
        y2 = (b[2] - l20 * y0 - l21 * y1) / l22;
        x[2] = y2 / l22;
        x[1] = (y1 - l21 * x[2]) / l11;
        x[0] = (y0 - l10 * x[1] - l20 * x[2]) / l00;
    } else {
        x[2] = SS_C(0.0);
        x[1] = y1 / l11;
        x[0] = (y0 - l10 * x[1]) / l00;
    }
    return 1;
}

/* ---- the model ---- */

/* Fitted platform orientations W_0..W_n of (world_from_p0, joint_deg). */
static void predict(const ss_robot *robot, const ss_real world_from_p0[9], const ss_real joint_deg[][2],
                    ss_real platform[][9]) {
    ss_real u[9];
    int j;
    memcpy(platform[0], world_from_p0, 9 * sizeof(ss_real));
    for (j = 0; j < robot->modules; ++j) {
        ss_matrix_from_joint(robot->joint_order, joint_deg[j][0], joint_deg[j][1], u);
        ss_matrix_multiply(platform[j], u, platform[j + 1]);
    }
}

/* World directions of joint j's (0-based) x and y axes, from the platforms on either side. */
static void joint_axes(ss_joint_order order, const ss_real lower[9], const ss_real upper[9], ss_real axis[6]) {
    if (order == SS_JOINT_ORDER_YX) { /* Ry(ty) Rx(tx): y is the lower platform's, x the upper's */
        column(upper, 0, axis);
        column(lower, 1, axis + 3);
    } else { /* Rx(tx) Ry(ty): x is the lower platform's, y the upper's */
        column(lower, 0, axis);
        column(upper, 1, axis + 3);
    }
}

/* Heading residual: the twist about the world z of e (swing-twist), 2 atan2(e10 - e01, 1 + tr e), rad. */
static ss_real heading_of(const ss_real e[9]) {
    return SS_C(2.0) * SS_ATAN2(e[3] - e[1], SS_C(1.0) + e[0] + e[4] + e[8]);
}

/* d residual_i / d w_i (3x3, rows tilt x, tilt y, heading), weights (rad^-1) included: a row is 0 when its weight is. */
static void sensor_jacobian(const ss_real e[9], ss_real tilt_weight, ss_real heading_weight, ss_real jac[9]) {
    const ss_real vx = e[6], vy = e[7], vz = e[8]; /* measured vertical in the fitted frame: e^T z */
    /* tilt: d(e^T z) = w x (e^T z) */
    jac[0] = SS_C(0.0);
    jac[1] = tilt_weight * vz;
    jac[2] = -tilt_weight * vy;
    jac[3] = -tilt_weight * vz;
    jac[4] = SS_C(0.0);
    jac[5] = tilt_weight * vx;
    jac[6] = jac[7] = jac[8] = SS_C(0.0);
    if (heading_weight > SS_C(0.0)) { /* heading = 2 atan2(N, D) with e <- e (I - [w]x) */
        const ss_real nn = e[3] - e[1], dd = SS_C(1.0) + e[0] + e[4] + e[8];
        const ss_real den = nn * nn + dd * dd;
        if (den > TINY) {
            const ss_real c = SS_C(2.0) * heading_weight / den;
            jac[6] = c * (dd * e[2] + nn * (e[5] - e[7]));
            jac[7] = c * (dd * e[5] + nn * (e[6] - e[2]));
            jac[8] = c * (-dd * (e[0] + e[4]) + nn * (e[1] - e[3]));
        }
    }
}

#define POINT(chain, k) (&(chain)->workspace.point[k])

/* Platforms, errors, headings and the cost of candidate k. */
static void evaluate(ss_chain *chain, int k) {
    const ss_robot *robot = chain->robot;
    const weights w = weights_of(chain);
    const int b = robot->modules + 1;
    ss_real cost = SS_C(0.0);
    int i;
    predict(robot, POINT(chain, k)->world_from_p0, (const ss_real(*)[2])POINT(chain, k)->joint_deg,
            POINT(chain, k)->platform);
    for (i = 0; i < b; ++i) {
        ss_real *e = POINT(chain, k)->error[i];
        ss_real tx, ty, psi, tilt_weight, heading_weight;
        sensor_weights(chain, &w, i, &tilt_weight, &heading_weight);
        if (!chain->used[i]) { /* dropped: no residual (its measurement may not even be finite) */
            memset(e, 0, 9 * sizeof(ss_real));
            e[0] = e[4] = e[8] = SS_C(1.0);
            POINT(chain, k)->heading_rad[i] = SS_C(0.0);
            continue;
        }
        ss_matrix_multiply_transposed(chain->workspace.measured[i], POINT(chain, k)->platform[i], e);
        tx = e[6] * tilt_weight;
        ty = e[7] * tilt_weight;
        psi = heading_of(e);
        POINT(chain, k)->heading_rad[i] = psi;
        cost += tx * tx + ty * ty;
        if (heading_weight > SS_C(0.0)) cost += robust_rho(w.loss, w.k, psi * heading_weight);
    }
    POINT(chain, k)->cost = SS_C(0.5) * cost;
}

/* Per-sensor information and gradient (the robust loss through robust_weight and robust_curvature) and the joint axes at candidate k. */
static void linearise(ss_chain *chain, int k) {
    const ss_robot *robot = chain->robot;
    const weights w = weights_of(chain);
    const int n = robot->modules;
    int i, r, c;
    for (i = 0; i <= n; ++i) {
        const ss_real *e = POINT(chain, k)->error[i];
        ss_real jac[9], f[3], rw[3], curvature, tilt_weight, heading_weight;
        ss_real *q = chain->workspace.info[i], *g = chain->workspace.gradient[i];
        int use;
        sensor_weights(chain, &w, i, &tilt_weight, &heading_weight);
        use = heading_weight > SS_C(0.0);
        sensor_jacobian(e, tilt_weight, heading_weight, jac);
        f[0] = e[6] * tilt_weight;
        f[1] = e[7] * tilt_weight;
        f[2] = use ? POINT(chain, k)->heading_rad[i] * heading_weight : SS_C(0.0);
        rw[0] = rw[1] = SS_C(1.0);
        rw[2] = use ? robust_weight(w.loss, w.k, f[2]) : SS_C(0.0);
        curvature = use ? robust_curvature(w.loss, w.k, f[2]) : SS_C(0.0);
        for (r = 0; r < 3; ++r) {
            g[r] = SS_C(0.0);
            for (c = 0; c < 3; ++c) g[r] += rw[c] * jac[3 * c + r] * f[c];
            for (c = r; c < 3; ++c) {
                const ss_real v = jac[r] * jac[c] + jac[3 + r] * jac[3 + c] + curvature * jac[6 + r] * jac[6 + c];
                q[3 * r + c] = q[3 * c + r] = v;
            }
        }
    }
    for (i = 0; i < n; ++i)
        joint_axes(robot->joint_order, POINT(chain, k)->platform[i], POINT(chain, k)->platform[i + 1],
                   chain->workspace.axis[i]);
}

/*
 * The damped Gauss-Newton step of the model sum_i g_i^T w_i + 1/2 w_i^T Q_i w_i, w_i = d + sum_{j<=i} A_j e_j,
 * by dynamic programming along the chain (docs/estimators.md, "Solving in O(n)"): backwards, the cost of
 * platforms j..n as a quadratic in w_(j-1) with e_j eliminated; then d, then forwards the e_j.
 * Returns 0 if a system is not positive definite.
 */
static int solve_step(ss_chain *chain, int k, ss_real lambda, ss_real d[3], ss_real e[][2]) {
    const int n = chain->robot->modules;
    const weights wt = weights_of(chain);
    const ss_real limit = chain->settings.joint_limit_deg;
    ss_real p_mat[9] = {0}, p_vec[3] = {0}, t_mat[9] = {0}; /* cost-to-go P, p; suffix sum of Q */
    ss_real g_sum[3] = {0};                                 /* suffix sum of g: the gradient is a^T g_sum */
    ss_real h[9], b[3], w[3];
    int j, r, c;
    for (j = n; j >= 1; --j) {
        const ss_real *q = chain->workspace.info[j], *g = chain->workspace.gradient[j];
        const ss_real *ax = chain->workspace.axis[j - 1], *ay = ax + 3;
        ss_real sm[9], sv[3], as[6], asv[2], kk[4], det, inv[4], m[6];
        for (r = 0; r < 9; ++r) {
            sm[r] = q[r] + p_mat[r];
            t_mat[r] += q[r];
        }
        for (r = 0; r < 3; ++r) {
            sv[r] = g[r] + p_vec[r];
            g_sum[r] += g[r];
        }
        for (c = 0; c < 3; ++c) { /* A^T S */
            as[c] = ax[0] * sm[c] + ax[1] * sm[3 + c] + ax[2] * sm[6 + c];
            as[3 + c] = ay[0] * sm[c] + ay[1] * sm[3 + c] + ay[2] * sm[6 + c];
        }
        asv[0] = dot3(ax, sv);
        asv[1] = dot3(ay, sv);
        kk[0] = dot3(as, ax);
        kk[1] = dot3(as, ay);
        kk[2] = dot3(as + 3, ax);
        kk[3] = dot3(as + 3, ay);
        { /* Marquardt damping on the diagonal of the full Hessian, a^T (sum_{i>=j} Q_i) a */
            ss_real tax[3], tay[3];
            for (r = 0; r < 3; ++r) {
                tax[r] = t_mat[3 * r] * ax[0] + t_mat[3 * r + 1] * ax[1] + t_mat[3 * r + 2] * ax[2];
                tay[r] = t_mat[3 * r] * ay[0] + t_mat[3 * r + 1] * ay[1] + t_mat[3 * r + 2] * ay[2];
            }
            kk[0] += lambda * (dot3(ax, tax) + wt.damping_floor);
            kk[3] += lambda * (dot3(ay, tay) + wt.damping_floor);
        }
        if (limit > SS_C(0.0)) { /* active set: an angle at its limit whose descent leads out stays there */
            const ss_real *angle = POINT(chain, k)->joint_deg[j - 1];
            for (r = 0; r < 2; ++r) {
                const ss_real grad = dot3(r == 0 ? ax : ay, g_sum);
                if ((angle[r] >= limit && grad < SS_C(0.0)) || (angle[r] <= -limit && grad > SS_C(0.0)))
                    kk[3 * r] += FIXED * (kk[3 * r] + wt.damping_floor);
            }
        }
        kk[1] = kk[2] = SS_C(0.5) * (kk[1] + kk[2]);
        det = kk[0] * kk[3] - kk[1] * kk[2];
        if (!(kk[0] > SS_C(0.0)) || !(det > SS_C(0.0))) return 0;
        inv[0] = kk[3] / det;
        inv[1] = -kk[1] / det;
        inv[2] = -kk[2] / det;
        inv[3] = kk[0] / det;
        for (c = 0; c < 3; ++c) { /* K^-1 A^T S */
            m[c] = inv[0] * as[c] + inv[1] * as[3 + c];
            m[3 + c] = inv[2] * as[c] + inv[3] * as[3 + c];
        }
        for (r = 0; r < 3; ++r) {
            for (c = 0; c < 3; ++c) p_mat[3 * r + c] = sm[3 * r + c] - (as[r] * m[c] + as[3 + r] * m[3 + c]);
            p_vec[r] = sv[r] - (m[r] * asv[0] + m[3 + r] * asv[1]);
        }
        memcpy(chain->workspace.gain[j - 1], as, sizeof as);
        memcpy(chain->workspace.gain_rhs[j - 1], asv, sizeof asv);
        memcpy(chain->workspace.gain_inverse[j - 1], inv, sizeof inv);
    }
    {
        const ss_real *q = chain->workspace.info[0], *g = chain->workspace.gradient[0];
        for (r = 0; r < 9; ++r) {
            h[r] = q[r] + p_mat[r];
            t_mat[r] += q[r];
        }
        for (r = 0; r < 3; ++r) {
            h[4 * r] += lambda * (t_mat[4 * r] + wt.damping_floor);
            b[r] = -(g[r] + p_vec[r]);
        }
        h[1] = h[3] = SS_C(0.5) * (h[1] + h[3]);
        h[2] = h[6] = SS_C(0.5) * (h[2] + h[6]);
        h[5] = h[7] = SS_C(0.5) * (h[5] + h[7]);
        /* Without any heading the base azimuth is a gauge freedom (the shape in P0 does not see it): held. */
        if (!solve_spd(h, b, any_heading(chain, &wt) ? 3 : 2, d)) return 0;
    }
    memcpy(w, d, sizeof w);
    for (j = 1; j <= n; ++j) {
        const ss_real *as = chain->workspace.gain[j - 1], *asv = chain->workspace.gain_rhs[j - 1];
        const ss_real *inv = chain->workspace.gain_inverse[j - 1], *ax = chain->workspace.axis[j - 1];
        const ss_real r0 = dot3(as, w) + asv[0], r1 = dot3(as + 3, w) + asv[1];
        e[j - 1][0] = -(inv[0] * r0 + inv[1] * r1);
        e[j - 1][1] = -(inv[2] * r0 + inv[3] * r1);
        for (r = 0; r < 3; ++r) w[r] += ax[r] * e[j - 1][0] + ax[3 + r] * e[j - 1][1];
    }
    return 1;
}

/* Joint angles into +-joint_limit_deg (a start outside, e.g. a direct solution beyond a limit, is moved in). */
static void clamp_to_limits(const ss_chain *chain, ss_real joint_deg[][2]) {
    const ss_real limit = chain->settings.joint_limit_deg;
    int j, a;
    if (!(limit > SS_C(0.0))) return;
    for (j = 0; j < chain->robot->modules; ++j)
        for (a = 0; a < 2; ++a) {
            if (joint_deg[j][a] > limit) joint_deg[j][a] = limit;
            if (joint_deg[j][a] < -limit) joint_deg[j][a] = -limit;
        }
}

/* Candidate `to` = candidate `from` moved by (d, e), joints clamped to the limits; returns the largest move, rad. */
static ss_real apply_step(ss_chain *chain, int from, int to, const ss_real d[3], const ss_real e[][2]) {
    const int n = chain->robot->modules;
    const ss_real limit = chain->settings.joint_limit_deg;
    ss_real r[9], largest = SS_C(0.0);
    int j, a;
    for (a = 0; a < 3; ++a)
        if (SS_FABS(d[a]) > largest) largest = SS_FABS(d[a]);
    rotation_from_vector(d, r);
    ss_matrix_multiply(r, POINT(chain, from)->world_from_p0, POINT(chain, to)->world_from_p0);
    orthonormalise(POINT(chain, to)->world_from_p0);
    for (j = 0; j < n; ++j) {
        for (a = 0; a < 2; ++a) {
            const ss_real old = POINT(chain, from)->joint_deg[j][a];
            ss_real v = old + e[j][a] * SS_DEG_FROM_RAD;
            if (limit > SS_C(0.0)) {
                if (v > limit) v = limit;
                if (v < -limit) v = -limit;
            }
            POINT(chain, to)->joint_deg[j][a] = v;
            if (SS_FABS(v - old) * SS_RAD_FROM_DEG > largest) largest = SS_FABS(v - old) * SS_RAD_FROM_DEG;
        }
    }
    return largest;
}

/* ---- inputs ---- */

typedef enum { INPUT_EULER_DEG, INPUT_QUATERNION, INPUT_MATRIX } input_kind;

static const size_t input_width[3] = {3, 4, 9};

/* world_from_platform of every used sensor into the workspace (the mounting undone, as ss_shape.c does);
 * a dropped sensor's input is not read. */
static ss_status load_measurements(ss_chain *chain, input_kind kind, const ss_real *in) {
    const ss_robot *robot = chain->robot;
    int i, k;
    for (i = 0; i <= robot->modules; ++i) {
        const ss_real *v = in + input_width[kind] * (size_t)i;
        ss_real m[9];
        ss_status st = SS_OK;
        if (!chain->used[i]) continue;
        switch (kind) {
        case INPUT_EULER_DEG:
            if (!SS_FINITE(v[0]) || !SS_FINITE(v[1]) || !SS_FINITE(v[2])) return SS_ERROR_NOT_FINITE;
            ss_matrix_from_euler_deg(v, m);
            break;
        case INPUT_QUATERNION: st = ss_matrix_from_quaternion(v, m); break;
        case INPUT_MATRIX:
            for (k = 0; k < 9; ++k) {
                if (!SS_FINITE(v[k])) return SS_ERROR_NOT_FINITE;
                m[k] = v[k];
            }
            break;
        }
        if (st != SS_OK) return st;
        if (robot->mounted[i])
            ss_matrix_multiply_transposed(m, robot->platform_from_sensor[i], chain->workspace.measured[i]);
        else
            memcpy(chain->workspace.measured[i], m, sizeof m);
    }
    return SS_OK;
}

/* Each sensor's accuracies this frame (workspace.sigma_rad): its own, plus the motion allowance: a sensor
 * that turned by the world rotation vector r since the previous frame is taken to have sampled up to
 * skew_frames * r away from the frame's instant (unsynchronised sensors), which adds skew_frames * |r_h|
 * to its tilt's sigma and skew_frames * |r_z| to its heading's (in quadrature); then the measurements
 * become the previous ones of the next frame. */
static void motion_allowance(ss_chain *chain) {
    const ss_real skew = chain->settings.skew_frames;
    int i;
    for (i = 0; i <= chain->robot->modules; ++i) {
        ss_real tilt = chain->tilt_accuracy_deg[i] * SS_RAD_FROM_DEG;
        ss_real heading = chain->heading_accuracy_deg[i] * SS_RAD_FROM_DEG;
        if (!chain->used[i]) { /* back after a gap: its turn since then is not one frame's */
            chain->previous_valid[i] = 0;
            continue;
        }
        if (skew > SS_C(0.0) && chain->previous_valid[i]) {
            ss_real r[9], h2, z;
            const ss_real *m = chain->workspace.measured[i];
            ss_matrix_multiply_transposed(m, chain->previous[i], r); /* world frame: M(t) M(t-1)^T */
            /* rotation vector, exact for small turns (sin of the angle beyond): (r21 - r12, r02 - r20, r10 - r01) / 2 */
            h2 = SS_C(0.25) * ((r[7] - r[5]) * (r[7] - r[5]) + (r[2] - r[6]) * (r[2] - r[6]));
            z = SS_C(0.5) * (r[3] - r[1]);
            tilt = SS_SQRT(tilt * tilt + skew * skew * h2);
            heading = SS_SQRT(heading * heading + skew * skew * z * z);
        }
        chain->workspace.sigma_rad[i][0] = tilt;
        chain->workspace.sigma_rad[i][1] = heading;
        memcpy(chain->previous[i], chain->workspace.measured[i], 9 * sizeof(ss_real));
        chain->previous_valid[i] = 1;
    }
}

/* The direct solution (nearest U-joint angles of consecutive sensors) of the loaded measurements. A dropped
 * sensor's orientation is stood in for from its neighbour below (or, for the base, above) and the current
 * state's joint angle between them, so the joints next to it start where the state has them. */
static void direct_solution(ss_chain *chain, ss_real world_from_p0[9], ss_real joint_deg[][2]) {
    const ss_robot *robot = chain->robot;
    const int n = robot->modules;
    ss_real rel[9], u[9];
    ss_joint joint;
    int i, j, first = 0;
    while (!chain->used[first]) ++first; /* at least one sensor is used (ss_chain_set_sensors_used) */
    for (i = first - 1; i >= 0; --i) {   /* below the first used sensor: W_i = W_(i+1) U_(i+1)^T */
        ss_matrix_from_joint(robot->joint_order, chain->joint_deg[i][0], chain->joint_deg[i][1], u);
        ss_matrix_multiply_transposed(chain->workspace.measured[i + 1], u, chain->workspace.measured[i]);
    }
    for (i = first + 1; i <= n; ++i) {   /* above it: W_i = W_(i-1) U_i */
        if (chain->used[i]) continue;
        ss_matrix_from_joint(robot->joint_order, chain->joint_deg[i - 1][0], chain->joint_deg[i - 1][1], u);
        ss_matrix_multiply(chain->workspace.measured[i - 1], u, chain->workspace.measured[i]);
    }
    memcpy(world_from_p0, chain->workspace.measured[0], 9 * sizeof(ss_real));
    orthonormalise(world_from_p0);
    for (j = 0; j < n; ++j) {
        ss_matrix_relative(chain->workspace.measured[j], chain->workspace.measured[j + 1], rel);
        ss_joint_from_matrix(robot->joint_order, rel, &joint, NULL);
        joint_deg[j][0] = joint.theta_x_deg;
        joint_deg[j][1] = joint.theta_y_deg;
    }
}

/* ---- the public calls ---- */

static int settings_ok(const ss_chain_settings *s, ss_status *why) {
    const ss_real values[7] = {s->tilt_accuracy_deg, s->heading_accuracy_deg,       s->robust_threshold,
                               s->joint_limit_deg,   s->step_tolerance_deg,         s->unobservable_elevation_deg,
                               s->skew_frames};
    int k;
    for (k = 0; k < 7; ++k) {
        if (!SS_FINITE(values[k])) {
            *why = SS_ERROR_NOT_FINITE;
            return 0;
        }
    }
    if (s->heading != SS_CHAIN_HEADING_ALL && s->heading != SS_CHAIN_HEADING_BASE && s->heading != SS_CHAIN_HEADING_NONE) {
        *why = SS_ERROR_ARGUMENT;
        return 0;
    }
    if (s->loss != SS_CHAIN_LOSS_CAUCHY && s->loss != SS_CHAIN_LOSS_HUBER) {
        *why = SS_ERROR_ARGUMENT;
        return 0;
    }
    *why = SS_ERROR_RANGE;
    return s->tilt_accuracy_deg > 0 && s->heading_accuracy_deg > 0 && s->robust_threshold > 0 &&
           s->joint_limit_deg >= 0 && s->max_iterations >= 1 && s->step_tolerance_deg > 0 &&
           s->unobservable_elevation_deg >= 0 && s->unobservable_elevation_deg <= 90 && s->skew_frames >= 0;
}

ss_status ss_chain_initialise(ss_chain *chain, const ss_robot *robot, const ss_chain_settings *settings) {
    ss_status why;
    int j;
    if (chain == NULL || robot == NULL || settings == NULL) return SS_ERROR_ARGUMENT;
    if (robot->modules < 1 || robot->modules > SS_MAX_MODULES) return SS_ERROR_ARGUMENT;
    if (!settings_ok(settings, &why)) return why;
    chain->robot = robot;
    chain->settings = *settings;
    chain->started = 0;
    chain->workspace.cold = 0;
    for (j = 0; j <= SS_MAX_MODULES; ++j) {
        chain->tilt_accuracy_deg[j] = settings->tilt_accuracy_deg;
        chain->heading_accuracy_deg[j] = settings->heading_accuracy_deg;
        chain->used[j] = 1;
        chain->previous_valid[j] = 0;
    }
    memset(chain->world_from_p0, 0, sizeof chain->world_from_p0);
    chain->world_from_p0[0] = chain->world_from_p0[4] = chain->world_from_p0[8] = SS_C(1.0);
    for (j = 0; j < SS_MAX_MODULES; ++j) chain->joint_deg[j][0] = chain->joint_deg[j][1] = SS_C(0.0);
    return SS_OK;
}

void ss_chain_reset(ss_chain *chain) {
    int i;
    if (chain == NULL) return;
    chain->started = 0;
    for (i = 0; i <= SS_MAX_MODULES; ++i) chain->previous_valid[i] = 0;
}

ss_status ss_chain_set_sensor_accuracy(ss_chain *chain, int sensor, ss_real tilt_accuracy_deg,
                                       ss_real heading_accuracy_deg) {
    if (chain == NULL || chain->robot == NULL || sensor < 0 || sensor > chain->robot->modules) return SS_ERROR_ARGUMENT;
    if (!SS_FINITE(tilt_accuracy_deg) || !SS_FINITE(heading_accuracy_deg)) return SS_ERROR_NOT_FINITE;
    if (!(tilt_accuracy_deg > 0) || !(heading_accuracy_deg > 0)) return SS_ERROR_RANGE;
    chain->tilt_accuracy_deg[sensor] = tilt_accuracy_deg;
    chain->heading_accuracy_deg[sensor] = heading_accuracy_deg;
    return SS_OK;
}

ss_status ss_chain_set_sensors_used(ss_chain *chain, const unsigned char *used) {
    int i, count = 0;
    if (chain == NULL || chain->robot == NULL) return SS_ERROR_ARGUMENT;
    for (i = 0; i <= chain->robot->modules; ++i) count += used == NULL || used[i] != 0;
    if (count == 0) return SS_ERROR_ARGUMENT;
    for (i = 0; i <= chain->robot->modules; ++i) chain->used[i] = (unsigned char)(used == NULL || used[i] != 0);
    return SS_OK;
}

ss_status ss_chain_set_state(ss_chain *chain, const ss_real world_from_p0[9], const ss_real *joint_deg) {
    ss_real m[9];
    int j, k;
    if (chain == NULL || world_from_p0 == NULL || joint_deg == NULL) return SS_ERROR_ARGUMENT;
    for (k = 0; k < 9; ++k)
        if (!SS_FINITE(world_from_p0[k])) return SS_ERROR_NOT_FINITE;
    for (j = 0; j < 2 * chain->robot->modules; ++j)
        if (!SS_FINITE(joint_deg[j])) return SS_ERROR_NOT_FINITE;
    memcpy(m, world_from_p0, sizeof m);
    orthonormalise(m);
    for (k = 0; k < 9; ++k)
        if (!SS_FINITE(m[k])) return SS_ERROR_RANGE; /* not a rotation: degenerate rows */
    memcpy(chain->world_from_p0, m, sizeof m);
    for (j = 0; j < chain->robot->modules; ++j) {
        chain->joint_deg[j][0] = joint_deg[2 * j];
        chain->joint_deg[j][1] = joint_deg[2 * j + 1];
    }
    chain->started = 2;
    return SS_OK;
}

static void fill_health(const ss_chain *chain, int k, int iterations, int converged, ss_chain_health *health) {
    const ss_robot *robot = chain->robot;
    const ss_chain_settings *s = &chain->settings;
    const int n = robot->modules;
    const ss_real limit = s->joint_limit_deg;
    int i;
    health->iterations = iterations;
    health->converged = converged;
    health->cost = chain->workspace.point[k].cost;
    health->distrusted_count = health->unobservable_count = health->at_limit_count = health->dropped_count = 0;
    for (i = 0; i <= n; ++i) {
        const ss_real *e = chain->workspace.point[k].error[i];
        const ss_real psi = chain->workspace.point[k].heading_rad[i];
        const ss_real threshold_rad = s->robust_threshold * chain->workspace.sigma_rad[i][1];
        health->heading_residual_deg[i] = psi * SS_DEG_FROM_RAD; /* a dropped sensor's error is the identity: 0 */
        health->tilt_residual_deg[i] = SS_ATAN2(SS_SQRT(e[6] * e[6] + e[7] * e[7]), e[8]) * SS_DEG_FROM_RAD;
        health->distrusted[i] = (unsigned char)(chain->used[i] && s->heading == SS_CHAIN_HEADING_ALL &&
                                                SS_FABS(psi) > threshold_rad);
        health->distrusted_count += health->distrusted[i];
        health->dropped[i] = (unsigned char)!chain->used[i];
        health->tilt_sigma_deg[i] = chain->used[i] ? chain->workspace.sigma_rad[i][0] * SS_DEG_FROM_RAD : SS_C(0.0);
        health->heading_sigma_deg[i] = chain->used[i] ? chain->workspace.sigma_rad[i][1] * SS_DEG_FROM_RAD : SS_C(0.0);
        health->dropped_count += health->dropped[i];
    }
    for (i = 0; i < n; ++i) {
        ss_real axis[6], nx, ny, nz, elevation;
        joint_axes(robot->joint_order, chain->workspace.point[k].platform[i], chain->workspace.point[k].platform[i + 1],
                   axis);
        nx = axis[1] * axis[5] - axis[2] * axis[4]; /* the cross-piece normal a_x x a_y */
        ny = axis[2] * axis[3] - axis[0] * axis[5];
        nz = axis[0] * axis[4] - axis[1] * axis[3];
        elevation = SS_ATAN2(SS_FABS(nz), SS_SQRT(nx * nx + ny * ny)) * SS_DEG_FROM_RAD;
        health->normal_elevation_deg[i] = elevation;
        health->unobservable[i] = (unsigned char)(elevation < s->unobservable_elevation_deg);
        health->unobservable_count += health->unobservable[i];
        if (limit > SS_C(0.0)) {
            health->at_limit_count += SS_FABS(chain->workspace.point[k].joint_deg[i][0]) >= limit;
            health->at_limit_count += SS_FABS(chain->workspace.point[k].joint_deg[i][1]) >= limit;
        }
    }
    memcpy(health->world_from_p0, chain->workspace.point[k].world_from_p0, sizeof health->world_from_p0);
}

/* Levenberg-Marquardt from candidate *cur for at most max_iterations linearisations; returns converged. */
static int minimise(ss_chain *chain, int *cur, int max_iterations, ss_real tolerance, int *iterations) {
    ss_real d[3], e[SS_MAX_MODULES][2];
    ss_real lambda = LAMBDA_START;
    int used = 0, converged = 0;
    evaluate(chain, *cur);
    while (used < max_iterations && !converged) {
        int accepted = 0;
        ++used;
        linearise(chain, *cur);
        while (!accepted) {
            if (!solve_step(chain, *cur, lambda, d, e)) {
                lambda *= SS_C(10.0);
            } else {
                const ss_real moved = apply_step(chain, *cur, 1 - *cur, d, (const ss_real(*)[2])e);
                evaluate(chain, 1 - *cur);
                if (POINT(chain, 1 - *cur)->cost <= POINT(chain, *cur)->cost) {
                    *cur = 1 - *cur;
                    accepted = 1;
                    lambda = lambda * SS_C(0.1) > LAMBDA_MIN ? lambda * SS_C(0.1) : LAMBDA_MIN;
                    if (moved < tolerance) converged = 1;
                } else if (moved < tolerance && lambda <= LAMBDA_SMALL) {
                    /* a Gauss-Newton step (damping too small to shorten it) below the tolerance that
                       did not lower the cost: the point is a minimum to within the tolerance. Its cost
                       rise is rounding: near a noise-free fit the cost itself is at the rounding floor
                       (1e-8 in float), so no relative test on it can tell. Shrinking the step further
                       cost up to 20 solves and cost evaluations per frame. */
                    converged = 1;
                    break;
                } else {
                    lambda *= SS_C(10.0);
                }
            }
            if (!accepted && lambda > LAMBDA_MAX) { /* no step lowers the cost: a minimum to working precision */
                converged = 1;
                break;
            }
        }
    }
    *iterations += used;
    return converged;
}

static int at_limit(const ss_chain *chain, const ss_real joint_deg[][2]) {
    const ss_real limit = chain->settings.joint_limit_deg;
    int j;
    if (!(limit > SS_C(0.0))) return 0;
    for (j = 0; j < chain->robot->modules; ++j)
        if (SS_FABS(joint_deg[j][0]) >= limit || SS_FABS(joint_deg[j][1]) >= limit) return 1;
    return 0;
}

/* Minimise from candidate *cur: a cold start first runs the least-squares phase (weights_of). */
static int fit(ss_chain *chain, int *cur, int cold, ss_real tolerance, int *iterations) {
    clamp_to_limits(chain, POINT(chain, *cur)->joint_deg);
    if (cold) {
        chain->workspace.cold = 1;
        minimise(chain, cur, chain->settings.max_iterations, tolerance * SS_C(1000.0), iterations);
        chain->workspace.cold = 0;
    }
    return minimise(chain, cur, chain->settings.max_iterations, tolerance, iterations);
}

static ss_status chain_one(ss_chain *chain, input_kind kind, const ss_real *in, const ss_shape *out,
                           ss_chain_health *health) {
    int cur = 0, iterations = 0, converged;
    ss_real tolerance;
    ss_status st;
    if (chain == NULL || chain->robot == NULL || out == NULL || out->joint_deg == NULL || in == NULL)
        return SS_ERROR_ARGUMENT;
    tolerance = chain->settings.step_tolerance_deg * SS_RAD_FROM_DEG;
    st = load_measurements(chain, kind, in);
    if (st != SS_OK) return st;
    motion_allowance(chain);
    if (chain->started == 0) {
        direct_solution(chain, POINT(chain, cur)->world_from_p0, POINT(chain, cur)->joint_deg);
    } else {
        memcpy(POINT(chain, cur)->world_from_p0, chain->world_from_p0, sizeof chain->world_from_p0);
        memcpy(POINT(chain, cur)->joint_deg, chain->joint_deg, sizeof chain->joint_deg);
    }
    converged = fit(chain, &cur, chain->started != 1, tolerance, &iterations);
    if (chain->started == 1 && at_limit(chain, (const ss_real(*)[2])POINT(chain, cur)->joint_deg)) {
        /* Held at a joint limit from a warm start: perhaps a mirrored basin cut off by the limit.
         * Try again cold from the direct solution and keep the lower cost. */
        const ss_real warm_cost = POINT(chain, cur)->cost;
        int other = 1 - cur, other_converged;
        memcpy(chain->world_from_p0, POINT(chain, cur)->world_from_p0, sizeof chain->world_from_p0);
        memcpy(chain->joint_deg, POINT(chain, cur)->joint_deg, sizeof chain->joint_deg);
        direct_solution(chain, POINT(chain, other)->world_from_p0, POINT(chain, other)->joint_deg);
        other_converged = fit(chain, &other, 1, tolerance, &iterations);
        if (POINT(chain, other)->cost < warm_cost) {
            cur = other;
            converged = other_converged;
        } else { /* back to the warm result */
            cur = 1 - other;
            memcpy(POINT(chain, cur)->world_from_p0, chain->world_from_p0, sizeof chain->world_from_p0);
            memcpy(POINT(chain, cur)->joint_deg, chain->joint_deg, sizeof chain->joint_deg);
            evaluate(chain, cur);
        }
    }
    chain->started = 1;
    memcpy(chain->world_from_p0, POINT(chain, cur)->world_from_p0, sizeof chain->world_from_p0);
    memcpy(chain->joint_deg, POINT(chain, cur)->joint_deg, sizeof chain->joint_deg);
    if (health != NULL) fill_health(chain, cur, iterations, converged, health);
    return ss_forward(chain->robot, &chain->joint_deg[0][0], out);
}

ss_status ss_chain_from_euler(ss_chain *chain, const ss_real *euler_deg, const ss_shape *out, ss_chain_health *health) {
    return chain_one(chain, INPUT_EULER_DEG, euler_deg, out, health);
}

ss_status ss_chain_from_quaternion(ss_chain *chain, const ss_real *wxyz, const ss_shape *out, ss_chain_health *health) {
    return chain_one(chain, INPUT_QUATERNION, wxyz, out, health);
}

ss_status ss_chain_from_matrix(ss_chain *chain, const ss_real *world_from_sensor, const ss_shape *out,
                               ss_chain_health *health) {
    return chain_one(chain, INPUT_MATRIX, world_from_sensor, out, health);
}

static ss_real *advance(ss_real *p, size_t by) { return p == NULL ? NULL : p + by; }

static ss_status chain_batch(ss_chain *chain, input_kind kind, size_t frames, const ss_real *in, const ss_shape *out,
                             ss_chain_health *health, size_t *failed_frame) {
    size_t f, n, b;
    ss_shape cur;
    if (failed_frame != NULL) *failed_frame = 0;
    if (chain == NULL || chain->robot == NULL || out == NULL || out->joint_deg == NULL || in == NULL)
        return SS_ERROR_ARGUMENT;
    n = (size_t)chain->robot->modules;
    b = n + 1;
    cur = *out;
    for (f = 0; f < frames; ++f) {
        const ss_status st = chain_one(chain, kind, in + f * input_width[kind] * b, &cur,
                                       health == NULL ? NULL : health + f);
        if (st != SS_OK) {
            if (failed_frame != NULL) *failed_frame = f;
            return st;
        }
        cur.joint_deg += 2 * n;
        cur.twist_deg = advance(cur.twist_deg, n);
        cur.xyz_mm = advance(cur.xyz_mm, 3 * b);
        cur.matrix = advance(cur.matrix, 9 * b);
        cur.rpy_deg = advance(cur.rpy_deg, 3 * b);
    }
    if (failed_frame != NULL) *failed_frame = frames;
    return SS_OK;
}

ss_status ss_chain_from_euler_batch(ss_chain *chain, size_t frames, const ss_real *euler_deg, const ss_shape *out,
                                    ss_chain_health *health, size_t *failed_frame) {
    return chain_batch(chain, INPUT_EULER_DEG, frames, euler_deg, out, health, failed_frame);
}

ss_status ss_chain_from_quaternion_batch(ss_chain *chain, size_t frames, const ss_real *wxyz, const ss_shape *out,
                                         ss_chain_health *health, size_t *failed_frame) {
    return chain_batch(chain, INPUT_QUATERNION, frames, wxyz, out, health, failed_frame);
}

ss_status ss_chain_residuals(const ss_chain *chain, const ss_real *world_from_platform, const ss_real world_from_p0[9],
                             const ss_real *joint_deg, ss_real *residual, ss_real *jacobian) {
    ss_real platform[SS_MAX_MODULES + 1][9], joints[SS_MAX_MODULES][2];
    ss_real axis[SS_MAX_MODULES][6], sigma[SS_MAX_MODULES + 1][2];
    const ss_robot *robot;
    weights w;
    int n, i, j, k, cols;
    if (chain == NULL || chain->robot == NULL || world_from_platform == NULL || world_from_p0 == NULL ||
        joint_deg == NULL || residual == NULL)
        return SS_ERROR_ARGUMENT;
    robot = chain->robot;
    n = robot->modules;
    cols = 2 * n + 3;
    w = weights_of(chain);
    for (i = 0; i <= n; ++i) { /* the sensors' own accuracies: no motion allowance */
        sigma[i][0] = chain->tilt_accuracy_deg[i] * SS_RAD_FROM_DEG;
        sigma[i][1] = chain->heading_accuracy_deg[i] * SS_RAD_FROM_DEG;
    }
    w.sigma_rad = (const ss_real(*)[2])sigma;
    for (k = 0; k < 9 * (n + 1); ++k)
        if (chain->used[k / 9] && !SS_FINITE(world_from_platform[k])) return SS_ERROR_NOT_FINITE;
    for (j = 0; j < n; ++j) {
        joints[j][0] = joint_deg[2 * j];
        joints[j][1] = joint_deg[2 * j + 1];
        if (!SS_FINITE(joints[j][0]) || !SS_FINITE(joints[j][1])) return SS_ERROR_NOT_FINITE;
    }
    predict(robot, world_from_p0, (const ss_real(*)[2])joints, platform);
    for (j = 0; j < n; ++j) joint_axes(robot->joint_order, platform[j], platform[j + 1], axis[j]);
    for (i = 0; i <= n; ++i) {
        ss_real e[9], jac[9], tilt_weight, heading_weight;
        sensor_weights(chain, &w, i, &tilt_weight, &heading_weight);
        if (chain->used[i]) {
            ss_matrix_multiply_transposed(world_from_platform + 9 * i, platform[i], e);
        } else { /* dropped: residuals and their rows 0 */
            memset(e, 0, sizeof e);
            e[0] = e[4] = e[8] = SS_C(1.0);
        }
        residual[3 * i] = e[6] * tilt_weight;
        residual[3 * i + 1] = e[7] * tilt_weight;
        residual[3 * i + 2] = heading_weight > SS_C(0.0) ? heading_of(e) * heading_weight : SS_C(0.0);
        if (jacobian == NULL) continue;
        sensor_jacobian(e, tilt_weight, heading_weight, jac);
        for (k = 0; k < 3; ++k) {
            ss_real *row = jacobian + (size_t)(3 * i + k) * (size_t)cols;
            const ss_real *jr = jac + 3 * k;
            row[0] = jr[0];
            row[1] = jr[1];
            row[2] = jr[2];
            for (j = 0; j < n; ++j) {
                row[3 + 2 * j] = j < i ? dot3(jr, axis[j]) : SS_C(0.0);
                row[4 + 2 * j] = j < i ? dot3(jr, axis[j] + 3) : SS_C(0.0);
            }
        }
    }
    return SS_OK;
}
