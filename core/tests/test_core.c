/*
 * The C core's own tests, built twice: double (test_core) and float (SS_USE_FLOAT,
 * test_core_float). No framework: every check counts as passed or failed, failures are
 * printed with what was expected and what came out, the last line is "N passed, N failed"
 * and the exit code is non-zero on any failure.
 *
 * Data: the language-neutral vectors in testdata/ (SS_TESTDATA_DIR; testdata/README.md),
 * written by testdata/generate.py from the numpy reference, never from this core.
 */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "snakesense/snakesense.h"
#include "buffers.h"
#include "check.h"
#include "vectors.h"

#ifndef SS_USE_FLOAT
#include "../src/ss_math.h" /* the private ss_atan2 and ss_sincos_deg (static inline) */
#endif

#ifndef SS_TESTDATA_DIR
#error "SS_TESTDATA_DIR must name the testdata/ folder"
#endif

#define PI_D 3.14159265358979323846
#define RAD_PER_DEG (PI_D / 180.0)

/* ------------------------------------------------------------------ bookkeeping */


/* Largest error seen and where. NaN counts as infinitely wrong. */
typedef struct {
    double max;
    int frame, item;
} worst;

static void worst_init(worst *w) {
    w->max = 0.0;
    w->frame = w->item = -1;
}

static void worst_add(worst *w, double err, int frame, int item) {
    if (err != err) err = INFINITY;
    if (w->frame < 0 || err > w->max) {
        w->max = err;
        w->frame = frame;
        w->item = item;
    }
}

static int check_worst(const char *what, const worst *w, double tol) {
    return check(w->max <= tol, "%s: max error %.3g (tolerance %.3g) at frame %d, item %d", what, w->max, tol,
                 w->frame, w->item);
}

/* ------------------------------------------------------------------ double-precision helpers (libm, not the core) */

static double wrap180(double a) {
    a = fmod(a, 360.0);
    if (a > 180.0) a -= 360.0;
    if (a < -180.0) a += 360.0;
    return a;
}

static void rot_from_euler_d(const double rpy_deg[3], double m[9]) {
    const double a = rpy_deg[0] * RAD_PER_DEG, b = rpy_deg[1] * RAD_PER_DEG, g = rpy_deg[2] * RAD_PER_DEG;
    const double ca = cos(a), sa = sin(a), cb = cos(b), sb = sin(b), cg = cos(g), sg = sin(g);
    m[0] = cg * cb;
    m[1] = cg * sb * sa - sg * ca;
    m[2] = cg * sb * ca + sg * sa;
    m[3] = sg * cb;
    m[4] = sg * sb * sa + cg * ca;
    m[5] = sg * sb * ca - cg * sa;
    m[6] = -sb;
    m[7] = cb * sa;
    m[8] = cb * ca;
}

static void mul_d(const double a[9], const double b[9], double c[9]) {
    int i, j;
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j) c[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
}

static void axis_rot_d(char axis, double deg, double m[9]) {
    const double c = cos(deg * RAD_PER_DEG), s = sin(deg * RAD_PER_DEG);
    int k;
    for (k = 0; k < 9; ++k) m[k] = 0.0;
    if (axis == 'x') {
        m[0] = 1; m[4] = c; m[5] = -s; m[7] = s; m[8] = c;
    } else if (axis == 'y') {
        m[4] = 1; m[0] = c; m[2] = s; m[6] = -s; m[8] = c;
    } else {
        m[8] = 1; m[0] = c; m[1] = -s; m[3] = s; m[4] = c;
    }
}

/* Ry(ty) Rz(twist) Rx(tx) for "yx", Rx(tx) Rz(twist) Ry(ty) for "xy" (docs/conventions.md). */
static void relative_d(ss_joint_order order, double tx, double ty, double twist, double m[9]) {
    double a[9], b[9], c[9], ab[9];
    axis_rot_d(order == SS_JOINT_ORDER_YX ? 'y' : 'x', order == SS_JOINT_ORDER_YX ? ty : tx, a);
    axis_rot_d('z', twist, b);
    axis_rot_d(order == SS_JOINT_ORDER_YX ? 'x' : 'y', order == SS_JOINT_ORDER_YX ? tx : ty, c);
    mul_d(a, b, ab);
    mul_d(ab, c, m);
}

/* Rotation angle of a^T b in degrees, robust near 0 and 180: atan2(|axis part|, cos part). */
static double geodesic_deg_d(const double a[9], const double b[9]) {
    double m[9], vx, vy, vz, tr;
    int i, j;
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j) m[3 * i + j] = a[i] * b[j] + a[3 + i] * b[3 + j] + a[6 + i] * b[6 + j];
    vx = m[7] - m[5];
    vy = m[2] - m[6];
    vz = m[3] - m[1];
    tr = m[0] + m[4] + m[8];
    return atan2(0.5 * sqrt(vx * vx + vy * vy + vz * vz), 0.5 * (tr - 1.0)) / RAD_PER_DEG;
}

static void to_d(const ss_real *in, double *out, int count) {
    int k;
    for (k = 0; k < count; ++k) out[k] = (double)in[k];
}

static void to_real(const double *in, ss_real *out, int count) {
    int k;
    for (k = 0; k < count; ++k) out[k] = (ss_real)in[k];
}

/* ------------------------------------------------------------------ tolerances */

/*
 * Euler angles of a body are compared one by one where cos(pitch) >= RPY_CONDITIONED.
 * Closer to gimbal lock roll and yaw are individually ill-conditioned (only their sum or
 * difference is defined), so there the orientation R(roll, pitch, yaw) is compared
 * geodesically instead, plus pitch on its own.
 */
#ifdef SS_USE_FLOAT
#define RPY_CONDITIONED 0.05
#else
#define RPY_CONDITIONED 1e-4
#endif

typedef struct {
    double joint_deg; /* joint angles and twist */
    double rpy_deg;   /* body orientation; roll and yaw get rpy_deg / cos(pitch) in the float build */
    double mm;        /* body positions */
    double matrix;    /* entries of p0_from_body */
} tolerances;

/*
 * Double build: 1e-9 mm and deg, the accuracy the vectors are written to (repr-exact).
 * Float build: every sensor angle is rounded to float on input (up to 180 deg * 2^-24, about
 * 1e-5 deg) and every sin, cos, product and atan2 adds a few FLT_EPSILON (1.2e-7) of rotation.
 * Joint angles come from one pair of sensors, so their error does not grow with n: 64 eps.
 * Body k's orientation is a product of k joint rotations, so its error grows (at most)
 * linearly in k: 16 eps per module. A position error is the sum of each module's length
 * times its orientation error, so it grows like n * total length: 16 eps * (n + 1) * length.
 * On the testdata cases these are 10x (rpy, n = 50) to 100x (positions) the measured errors.
 */
static tolerances case_tolerances(int n, double total_length_mm) {
    tolerances t;
#ifdef SS_USE_FLOAT
    const double per_module_rad = 16.0 * FLT_EPSILON;
    t.joint_deg = 64.0 * FLT_EPSILON / RAD_PER_DEG;
    t.rpy_deg = (double)(n + 1) * per_module_rad / RAD_PER_DEG;
    t.matrix = (double)(n + 1) * per_module_rad;
    t.mm = (double)(n + 1) * per_module_rad * total_length_mm + 1e-4;
#else
    (void)n;
    (void)total_length_mm;
    t.joint_deg = 1e-9;
    t.rpy_deg = 1e-9;
    t.mm = 1e-9;
    t.matrix = 1e-11;
#endif
    return t;
}

/* Compare one body's rpy with the expected one; returns the error in tolerance units (<= 1 passes). */
static double rpy_error(const double exp[3], const double got[3], double tol_deg, int *roll_convention_ok) {
    const double cos_pitch = cos(exp[1] * RAD_PER_DEG);
    double e = fabs(got[1] - exp[1]) / tol_deg, r;
    *roll_convention_ok = 1;
    if (fabs(cos_pitch) >= RPY_CONDITIONED) {
#ifdef SS_USE_FLOAT
        const double tol_ry = tol_deg / fabs(cos_pitch);
#else
        const double tol_ry = tol_deg;
#endif
        r = fabs(wrap180(got[0] - exp[0])) / tol_ry;
        if (r > e) e = r;
        r = fabs(wrap180(got[2] - exp[2])) / tol_ry;
        if (r > e) e = r;
    } else {
        double me[9], mg[9];
        rot_from_euler_d(exp, me);
        rot_from_euler_d(got, mg);
        r = geodesic_deg_d(me, mg) / tol_deg;
        if (r > e) e = r;
#ifndef SS_USE_FLOAT
        /* core and reference share the gimbal threshold (1e-12) in double: roll is 0 in both */
        if (exp[0] == 0.0 && got[0] != 0.0) *roll_convention_ok = 0;
#endif
    }
    return e != e ? INFINITY : e;
}

/* ------------------------------------------------------------------ robot files */

static int robot_file_error(const vec_toml *doc, const vec_toml_entry *e, const char *what) {
    fprintf(stderr, "%s:%d: key \"%s\": %s\n", doc->path, e ? e->line : 0, e ? e->key : "?", what);
    return -1;
}

/* Build an ss_robot from a robot TOML file (docs/formats.md). @return 0 or -1 after printing why. */
static int robot_from_toml(const char *path, ss_robot *robot, int *modules, double *total_length_mm) {
    vec_toml doc;
    ss_robot_settings s = ss_robot_settings_default;
    const vec_toml_entry *e;
    int k, j, count;
    ss_status st;
    if (vec_toml_read(path, &doc) != 0) return -1;
    for (k = 0; k < doc.count; ++k) { /* unknown keys are errors */
        const vec_toml_entry *x = &doc.entries[k];
        const int top = x->table[0] == '\0', tool = strcmp(x->table, "tool") == 0, mod = strcmp(x->table, "module") == 0;
        const int known = (top && (!strcmp(x->key, "name") || !strcmp(x->key, "modules") || !strcmp(x->key, "d1_mm") ||
                                   !strcmp(x->key, "d2_mm") || !strcmp(x->key, "joint_order") ||
                                   !strcmp(x->key, "joint_limit_deg"))) ||
                          (tool && x->index < 0 && (!strcmp(x->key, "xyz_mm") || !strcmp(x->key, "rpy_deg"))) ||
                          (mod && x->index >= 0 && (!strcmp(x->key, "d1_mm") || !strcmp(x->key, "d2_mm")));
        if (!known) return robot_file_error(&doc, x, "unknown key");
    }
    e = vec_toml_find(&doc, "", -1, "modules");
    if (e == NULL || e->kind != VEC_TOML_NUMBER || !e->is_integer) return robot_file_error(&doc, e, "integer modules required");
    s.modules = (int)e->number;
    e = vec_toml_find(&doc, "", -1, "d1_mm");
    if (e == NULL || e->kind != VEC_TOML_NUMBER) return robot_file_error(&doc, e, "number d1_mm required");
    s.d1_mm = (ss_real)e->number;
    e = vec_toml_find(&doc, "", -1, "d2_mm");
    if (e == NULL || e->kind != VEC_TOML_NUMBER) return robot_file_error(&doc, e, "number d2_mm required");
    s.d2_mm = (ss_real)e->number;
    e = vec_toml_find(&doc, "", -1, "joint_order");
    if (e != NULL) {
        if (e->kind == VEC_TOML_STRING && !strcmp(e->string, "yx")) s.joint_order = SS_JOINT_ORDER_YX;
        else if (e->kind == VEC_TOML_STRING && !strcmp(e->string, "xy")) s.joint_order = SS_JOINT_ORDER_XY;
        else return robot_file_error(&doc, e, "must be \"yx\" or \"xy\"");
    }
    e = vec_toml_find(&doc, "", -1, "joint_limit_deg");
    if (e != NULL && (e->kind != VEC_TOML_NUMBER || !(e->number > 0.0 && e->number <= 180.0)))
        return robot_file_error(&doc, e, "must be a number in (0, 180]");
    e = vec_toml_find(&doc, "", -1, "name");
    if (e != NULL && e->kind != VEC_TOML_STRING) return robot_file_error(&doc, e, "must be a string");
    for (k = 0; k < 2; ++k) {
        e = vec_toml_find(&doc, "tool", -1, k == 0 ? "xyz_mm" : "rpy_deg");
        if (e == NULL) continue;
        if (e->kind != VEC_TOML_ARRAY || e->array_len != 3) return robot_file_error(&doc, e, "must be 3 numbers");
        for (j = 0; j < 3; ++j) {
            if (k == 0) s.tool_xyz_mm[j] = (ss_real)e->array[j];
            else s.tool_rpy_deg[j] = (ss_real)e->array[j];
        }
    }
    st = ss_robot_initialise(robot, &s);
    if (st != SS_OK) {
        fprintf(stderr, "%s: ss_robot_initialise: %s\n", path, ss_status_string(st));
        return -1;
    }
    count = vec_toml_array_count(&doc, "module");
    if (count > s.modules) {
        fprintf(stderr, "%s: %d [[module]] tables for %d modules\n", path, count, s.modules);
        return -1;
    }
    for (j = 0; j < count; ++j) {
        const vec_toml_entry *d1 = vec_toml_find(&doc, "module", j, "d1_mm");
        const vec_toml_entry *d2 = vec_toml_find(&doc, "module", j, "d2_mm");
        if ((d1 != NULL && d1->kind != VEC_TOML_NUMBER) || (d2 != NULL && d2->kind != VEC_TOML_NUMBER))
            return robot_file_error(&doc, d1 ? d1 : d2, "must be a number");
        st = ss_robot_set_module(robot, j + 1, d1 ? (ss_real)d1->number : robot->d1_mm[j],
                                 d2 ? (ss_real)d2->number : robot->d2_mm[j]);
        if (st != SS_OK) {
            fprintf(stderr, "%s: [[module]] %d: %s\n", path, j + 1, ss_status_string(st));
            return -1;
        }
    }
    *modules = s.modules;
    *total_length_mm = 0.0;
    for (j = 0; j < s.modules; ++j) *total_length_mm += (double)robot->d1_mm[j] + (double)robot->d2_mm[j];
    *total_length_mm += sqrt((double)(s.tool_xyz_mm[0] * s.tool_xyz_mm[0] + s.tool_xyz_mm[1] * s.tool_xyz_mm[1] +
                                      s.tool_xyz_mm[2] * s.tool_xyz_mm[2]));
    return 0;
}

/* ------------------------------------------------------------------ cases */

typedef struct {
    char name[64];
    int n, frames;
    ss_robot robot;
    double total_length_mm;
    double *euler; /* [T][n+1][3] */
    double *quat;  /* [T][n+1][4], NULL without quat.csv */
    double *joint; /* [T][n][2] expected */
    double *twist; /* [T][n] expected */
    double *xyz;   /* [T][n+1][3] expected */
    double *rpy;   /* [T][n+1][3] expected */
} case_data;

static void case_free(case_data *c) {
    free(c->euler);
    free(c->quat);
    free(c->joint);
    free(c->twist);
    free(c->xyz);
    free(c->rpy);
}

/* Read columns "<prefix><i><suffix[k]>" for i = first..first+count-1 into out[T][count][nsuffix]. */
static int read_block(const vec_csv *t, int frames, const char *prefix, int first, int count, const char *const *suffix,
                      int nsuffix, double *out) {
    int f, i, k, error = 0;
    char name[64];
    for (f = 0; f < frames; ++f)
        for (i = 0; i < count; ++i)
            for (k = 0; k < nsuffix; ++k) {
                snprintf(name, sizeof name, "%s%d%s", prefix, first + i, suffix[k]);
                out[((size_t)f * (size_t)count + (size_t)i) * (size_t)nsuffix + (size_t)k] =
                    vec_csv_number(t, f, name, &error);
                if (error) return -1;
            }
    return 0;
}

static int load_case(const char *name, int modules, int frames, int has_quat, case_data *c) {
    static const char *const rpy_sfx[3] = {"_roll_deg", "_pitch_deg", "_yaw_deg"};
    static const char *const q_sfx[4] = {"_qw", "_qx", "_qy", "_qz"};
    static const char *const joint_sfx[2] = {"_x_deg", "_y_deg"};
    static const char *const twist_sfx[1] = {"_twist_deg"};
    static const char *const xyz_sfx[3] = {"_x_mm", "_y_mm", "_z_mm"};
    char path[1024];
    vec_csv angles, shape, twist, quat;
    int n, f, k, ok = 0, error = 0;
    memset(c, 0, sizeof *c);
    snprintf(c->name, sizeof c->name, "%s", name);
    snprintf(path, sizeof path, "%s/cases/%s/robot.toml", SS_TESTDATA_DIR, name);
    if (robot_from_toml(path, &c->robot, &c->n, &c->total_length_mm) != 0) return -1;
    n = c->n;
    if (n != modules) {
        fprintf(stderr, "%s: %d modules, cases.csv says %d\n", path, n, modules);
        return -1;
    }
    c->frames = frames;
    snprintf(path, sizeof path, "%s/cases/%s/angles.csv", SS_TESTDATA_DIR, name);
    if (vec_csv_read(path, &angles) != 0) return -1;
    snprintf(path, sizeof path, "%s/cases/%s/shape.csv", SS_TESTDATA_DIR, name);
    if (vec_csv_read(path, &shape) != 0) {
        vec_csv_free(&angles);
        return -1;
    }
    snprintf(path, sizeof path, "%s/cases/%s/twist.csv", SS_TESTDATA_DIR, name);
    if (vec_csv_read(path, &twist) != 0) {
        vec_csv_free(&angles);
        vec_csv_free(&shape);
        return -1;
    }
    memset(&quat, 0, sizeof quat);
    if (has_quat) {
        snprintf(path, sizeof path, "%s/cases/%s/quat.csv", SS_TESTDATA_DIR, name);
        if (vec_csv_read(path, &quat) != 0) goto done;
    }
    if (angles.rows != frames || shape.rows != frames || twist.rows != frames || (has_quat && quat.rows != frames)) {
        fprintf(stderr, "%s: row counts differ from cases.csv's %d frames\n", name, frames);
        goto done;
    }
    for (f = 0; f < frames; ++f) { /* same time stamps everywhere */
        const double t = vec_csv_number(&angles, f, "t_s", &error);
        if (vec_csv_number(&shape, f, "t_s", &error) != t || vec_csv_number(&twist, f, "t_s", &error) != t ||
            (has_quat && vec_csv_number(&quat, f, "t_s", &error) != t) || error) {
            fprintf(stderr, "%s: t_s differs between files at frame %d\n", name, f);
            goto done;
        }
    }
    c->euler = (double *)xmalloc(sizeof(double) * (size_t)frames * (size_t)(n + 1) * 3);
    c->joint = (double *)xmalloc(sizeof(double) * (size_t)frames * (size_t)n * 2);
    c->twist = (double *)xmalloc(sizeof(double) * (size_t)frames * (size_t)n);
    c->xyz = (double *)xmalloc(sizeof(double) * (size_t)frames * (size_t)(n + 1) * 3);
    c->rpy = (double *)xmalloc(sizeof(double) * (size_t)frames * (size_t)(n + 1) * 3);
    if (read_block(&angles, frames, "s", 0, n + 1, rpy_sfx, 3, c->euler) != 0) goto done;
    if (read_block(&shape, frames, "j", 1, n, joint_sfx, 2, c->joint) != 0) goto done;
    if (read_block(&twist, frames, "j", 1, n, twist_sfx, 1, c->twist) != 0) goto done;
    {
        /* bodies p1..pn via read_block, then g by name */
        double *xyz_p = (double *)xmalloc(sizeof(double) * (size_t)frames * (size_t)n * 3);
        double *rpy_p = (double *)xmalloc(sizeof(double) * (size_t)frames * (size_t)n * 3);
        int r1 = read_block(&shape, frames, "p", 1, n, xyz_sfx, 3, xyz_p);
        int r2 = r1 == 0 ? read_block(&shape, frames, "p", 1, n, rpy_sfx, 3, rpy_p) : -1;
        if (r1 == 0 && r2 == 0) {
            for (f = 0; f < frames; ++f) {
                memcpy(c->xyz + (size_t)f * (size_t)(n + 1) * 3, xyz_p + (size_t)f * (size_t)n * 3,
                       sizeof(double) * (size_t)n * 3);
                memcpy(c->rpy + (size_t)f * (size_t)(n + 1) * 3, rpy_p + (size_t)f * (size_t)n * 3,
                       sizeof(double) * (size_t)n * 3);
                for (k = 0; k < 3; ++k) {
                    char col[32];
                    snprintf(col, sizeof col, "g%s", xyz_sfx[k]);
                    c->xyz[((size_t)f * (size_t)(n + 1) + (size_t)n) * 3 + (size_t)k] = vec_csv_number(&shape, f, col, &error);
                    snprintf(col, sizeof col, "g%s", rpy_sfx[k]);
                    c->rpy[((size_t)f * (size_t)(n + 1) + (size_t)n) * 3 + (size_t)k] = vec_csv_number(&shape, f, col, &error);
                }
            }
        }
        free(xyz_p);
        free(rpy_p);
        if (r1 != 0 || r2 != 0 || error) goto done;
    }
    if (has_quat) {
        c->quat = (double *)xmalloc(sizeof(double) * (size_t)frames * (size_t)(n + 1) * 4);
        if (read_block(&quat, frames, "s", 0, n + 1, q_sfx, 4, c->quat) != 0) goto done;
    }
    ok = 1;
done:
    vec_csv_free(&angles);
    vec_csv_free(&shape);
    vec_csv_free(&twist);
    if (has_quat) vec_csv_free(&quat);
    if (!ok) case_free(c);
    return ok ? 0 : -1;
}

/*
 * Compare outputs with the case's expected values: joint angles, twist (expected twist, or
 * exactly 0 for forward kinematics), every body's position, Euler angles and matrix.
 */
static void compare_outputs(const case_data *c, const char *path, const outputs *o, int twist_zero, int frames,
                            const tolerances *tol) {
    const int n = c->n, b = n + 1;
    worst wj, wt, wx, wr, wm;
    int f, i, k, roll_bad = 0, roll_bad_frame = -1;
    char what[160];
    worst_init(&wj);
    worst_init(&wt);
    worst_init(&wx);
    worst_init(&wr);
    worst_init(&wm);
    for (f = 0; f < frames; ++f) {
        for (i = 0; i < n; ++i) {
            const size_t at = (size_t)f * (size_t)n + (size_t)i;
            for (k = 0; k < 2; ++k) worst_add(&wj, fabs(wrap180((double)o->joint[2 * at + (size_t)k] - c->joint[2 * at + (size_t)k])), f, i + 1);
            worst_add(&wt, twist_zero ? ((double)o->twist[at] == 0.0 ? 0.0 : INFINITY)
                                      : fabs((double)o->twist[at] - c->twist[at]), f, i + 1);
        }
        for (i = 0; i < b; ++i) {
            const size_t at = (size_t)f * (size_t)b + (size_t)i;
            double got_rpy[3], exp_m[9], got_m[9];
            int roll_ok;
            for (k = 0; k < 3; ++k) worst_add(&wx, fabs((double)o->xyz[3 * at + (size_t)k] - c->xyz[3 * at + (size_t)k]), f, i + 1);
            to_d(o->rpy + 3 * at, got_rpy, 3);
            worst_add(&wr, rpy_error(c->rpy + 3 * at, got_rpy, tol->rpy_deg, &roll_ok), f, i + 1);
            if (!roll_ok && !roll_bad++) roll_bad_frame = f;
            rot_from_euler_d(c->rpy + 3 * at, exp_m);
            to_d(o->matrix + 9 * at, got_m, 9);
            for (k = 0; k < 9; ++k) worst_add(&wm, fabs(got_m[k] - exp_m[k]), f, i + 1);
        }
    }
    snprintf(what, sizeof what, "%s %s: joint angles (deg)", c->name, path);
    check_worst(what, &wj, tol->joint_deg);
    snprintf(what, sizeof what, "%s %s: twist (deg)%s", c->name, path, twist_zero ? " must be exactly 0" : "");
    check_worst(what, &wt, twist_zero ? 0.0 : tol->joint_deg);
    snprintf(what, sizeof what, "%s %s: body xyz (mm)", c->name, path);
    check_worst(what, &wx, tol->mm);
    snprintf(what, sizeof what, "%s %s: body rpy (in units of the tolerance %.3g deg)", c->name, path, tol->rpy_deg);
    check_worst(what, &wr, 1.0);
    snprintf(what, sizeof what, "%s %s: body p0_from_body vs R(expected rpy)", c->name, path);
    check_worst(what, &wm, tol->matrix);
    check(roll_bad == 0, "%s %s: %d gimbal-locked bodies with roll != 0 (first at frame %d)", c->name, path, roll_bad,
          roll_bad_frame);
    printf("info [%s] %-9s %-16s joint %.2e  twist %.2e  xyz %.2e mm  rpy %.2e tol  matrix %.2e\n", BUILD_NAME, c->name,
           path, wj.max, wt.max, wx.max, wr.max, wm.max);
}

typedef ss_status (*single_fn)(const ss_robot *, const ss_real *, const ss_shape *);
typedef ss_status (*batch_fn)(const ss_robot *, size_t, const ss_real *, const ss_shape *, size_t *);

/* One input encoding of a case (width values per sensor), per frame and as one batch, against the expected outputs. */
static void run_input(const case_data *c, outputs *o, const tolerances *tol, const char *name, single_fn single,
                      batch_fn batch, const ss_real *in, int width) {
    const int b = c->n + 1, frames = c->frames;
    char what[64];
    int f, bad, bad_frame;
    size_t failed;
    ss_status st;
    ss_shape s0;
    outputs_clear(o);
    for (f = 0, bad = 0, bad_frame = -1; f < frames; ++f) {
        const ss_shape s = shape_at(o, f);
        st = single(&c->robot, in + (size_t)f * (size_t)b * (size_t)width, &s);
        if (st != SS_OK && !bad++) bad_frame = f;
    }
    check(bad == 0, "%s %s per frame: %d frames failed (first %d)", c->name, name, bad, bad_frame);
    compare_outputs(c, name, o, 0, frames, tol);
    outputs_clear(o);
    s0 = shape_at(o, 0);
    st = batch(&c->robot, (size_t)frames, in, &s0, &failed);
    check(st == SS_OK && failed == (size_t)frames, "%s %s batch: status %d, failed_frame %lu of %d", c->name, name,
          (int)st, (unsigned long)failed, frames);
    snprintf(what, sizeof what, "%s_batch", name);
    compare_outputs(c, what, o, 0, frames, tol);
}

static void run_case(const case_data *c) {
    const int n = c->n, b = n + 1, frames = c->frames;
    const tolerances tol = case_tolerances(n, c->total_length_mm);
    outputs o;
    ss_real *in = (ss_real *)xmalloc(sizeof(ss_real) * (size_t)frames * (size_t)b * 9);
    ss_real *joint_in = (ss_real *)xmalloc(sizeof(ss_real) * (size_t)frames * (size_t)n * 2);
    int f, bad, bad_frame;
    size_t failed;
    ss_status st;
    ss_shape s0;
    outputs_alloc(&o, n, frames);

    /* Euler angles, then quaternions (random signs, some not of unit norm): frame by frame and as one batch */
    to_real(c->euler, in, frames * b * 3);
    run_input(c, &o, &tol, "euler", ss_shape_from_euler, ss_shape_from_euler_batch, in, 3);
    if (c->quat != NULL) {
        to_real(c->quat, in, frames * b * 4);
        run_input(c, &o, &tol, "quaternion", ss_shape_from_quaternion, ss_shape_from_quaternion_batch, in, 4);
    }

    /* forward kinematics of the true joint angles */
    to_real(c->joint, joint_in, frames * n * 2);
    outputs_clear(&o);
    s0 = shape_at(&o, 0);
    st = ss_forward_batch(&c->robot, (size_t)frames, joint_in, &s0, &failed);
    check(st == SS_OK && failed == (size_t)frames, "%s ss_forward_batch: status %d, failed_frame %lu", c->name, (int)st,
          (unsigned long)failed);
    compare_outputs(c, "forward", &o, 1, frames, &tol);

    /*
     * Round trip: the forward poses, turned by an arbitrary base orientation, as sensor
     * matrices -> ss_shape_from_matrix must give back the joint angles and poses.
     */
    {
        outputs o2;
        worst wj;
        char what[128];
        outputs_alloc(&o2, n, frames);
        outputs_clear(&o2);
        for (f = 0, bad = 0, bad_frame = -1; f < frames; ++f) {
            double base_rpy[3], base[9], body[9], world[9];
            int i;
            ss_shape s = shape_at(&o2, f);
            base_rpy[0] = uniform(-30, 30);
            base_rpy[1] = uniform(-30, 30);
            base_rpy[2] = uniform(-180, 180);
            rot_from_euler_d(base_rpy, base);
            to_real(base, in, 9);
            for (i = 0; i < n; ++i) {
                to_d(o.matrix + ((size_t)f * (size_t)b + (size_t)i) * 9, body, 9);
                mul_d(base, body, world);
                to_real(world, in + 9 * (size_t)(i + 1), 9);
            }
            st = ss_shape_from_matrix(&c->robot, in, &s);
            if (st != SS_OK && !bad++) bad_frame = f;
        }
        check(bad == 0, "%s ss_shape_from_matrix round trip: %d frames failed (first %d)", c->name, bad, bad_frame);
        worst_init(&wj);
        for (f = 0; f < frames * n * 2; ++f) worst_add(&wj, fabs(wrap180((double)o2.joint[f] - c->joint[f])), f / (2 * n), (f / 2) % n + 1);
        snprintf(what, sizeof what, "%s forward -> ss_shape_from_matrix round trip: joint angles (deg)", c->name);
        check_worst(what, &wj, tol.joint_deg);
        worst_init(&wj);
        for (f = 0; f < frames * n; ++f) worst_add(&wj, fabs((double)o2.twist[f]), f / n, f % n + 1);
        snprintf(what, sizeof what, "%s forward -> ss_shape_from_matrix round trip: twist (deg)", c->name);
        check_worst(what, &wj, tol.joint_deg);
        worst_init(&wj);
        for (f = 0; f < frames * b * 3; ++f) worst_add(&wj, fabs((double)o2.xyz[f] - c->xyz[f]), f / (3 * b), (f / 3) % b + 1);
        snprintf(what, sizeof what, "%s forward -> ss_shape_from_matrix round trip: xyz (mm)", c->name);
        check_worst(what, &wj, tol.mm);
        outputs_free(&o2);
    }
    outputs_free(&o);
    free(in);
    free(joint_in);
}

static void test_cases(void) {
    char path[1024];
    vec_csv index;
    int r, loaded = 0;
    snprintf(path, sizeof path, "%s/cases.csv", SS_TESTDATA_DIR);
    if (!check(vec_csv_read(path, &index) == 0, "read %s", path)) return;
    for (r = 0; r < index.rows; ++r) {
        int error = 0;
        const char *name = vec_csv_text(&index, r, "name");
        const int modules = (int)vec_csv_number(&index, r, "modules", &error);
        const int frames = (int)vec_csv_number(&index, r, "frames", &error);
        const int has_quat = (int)vec_csv_number(&index, r, "quaternions", &error);
        case_data c;
        if (!check(name != NULL && !error, "%s row %d", path, r + 2)) continue;
        if (!check(load_case(name, modules, frames, has_quat, &c) == 0, "load case %s", name)) continue;
        ++loaded;
        run_case(&c);
        case_free(&c);
    }
    check(loaded >= 8, "%d cases loaded from %s (expected at least 8)", loaded, path);
    vec_csv_free(&index);
}

/* ------------------------------------------------------------------ math_vectors.csv */

#ifdef SS_USE_FLOAT
#define MV_TOL_ENTRY 2e-6 /* matrix / quaternion entries: a few FLT_EPSILON */
#define MV_TOL_DEG 1e-3   /* angles: float angle resolution near 180 deg is 1.5e-5 deg; atan2 of near-singular rows more */
#else
#define MV_TOL_ENTRY 1e-13
#define MV_TOL_DEG 1e-9
#endif

static void test_math_vectors(void) {
    char path[1024];
    vec_csv t;
    int r, k, rows[6] = {0, 0, 0, 0, 0, 0};
    worst w[6];
    static const char *const kinds[6] = {"euler_to_matrix", "matrix_to_euler", "quaternion_to_matrix",
                                         "matrix_to_quaternion", "joint_to_matrix", "joint_from_matrix"};
    snprintf(path, sizeof path, "%s/math_vectors.csv", SS_TESTDATA_DIR);
    if (!check(vec_csv_read(path, &t) == 0, "read %s", path)) return;
    for (k = 0; k < 6; ++k) worst_init(&w[k]);
    for (r = 0; r < t.rows; ++r) {
        const char *kind = vec_csv_text(&t, r, "kind"), *order_s = vec_csv_text(&t, r, "order");
        const char *status = vec_csv_text(&t, r, "status");
        double in[9], out[9];
        ss_real in_r[9], got[9];
        char col[8];
        int kk, ni = 0, no = 0, error = 0;
        ss_joint_order order = SS_JOINT_ORDER_YX;
        if (kind == NULL || order_s == NULL || status == NULL) {
            check(0, "%s:%d: missing kind/order/status", path, r + 2);
            continue;
        }
        for (kk = 0; kk < 9; ++kk) { /* the leading non-empty in/out cells */
            snprintf(col, sizeof col, "in%d", kk);
            if (*vec_csv_text(&t, r, col) != '\0') in[ni++] = vec_csv_number(&t, r, col, &error);
            snprintf(col, sizeof col, "out%d", kk);
            if (*vec_csv_text(&t, r, col) != '\0') out[no++] = vec_csv_number(&t, r, col, &error);
        }
        if (!check(!error, "%s:%d: unreadable numbers", path, r + 2)) continue;
        if (!strcmp(order_s, "xy")) order = SS_JOINT_ORDER_XY;
        to_real(in, in_r, ni);
        for (kk = 0; kk < 6; ++kk) {
            if (!strcmp(kind, kinds[kk])) break;
        }
        if (!check(kk < 6, "%s:%d: unknown kind \"%s\"", path, r + 2, kind)) continue;
        rows[kk]++;
        if (kk == 0) { /* euler_to_matrix */
            ss_matrix_from_euler_deg(in_r, got);
            for (k = 0; k < 9; ++k) worst_add(&w[0], fabs((double)got[k] - out[k]), r + 2, k);
        } else if (kk == 1) { /* matrix_to_euler */
            double g[3];
            int roll_ok;
            ss_euler_deg_from_matrix(in_r, got);
            to_d(got, g, 3);
            worst_add(&w[1], rpy_error(out, g, MV_TOL_DEG, &roll_ok) * MV_TOL_DEG, r + 2, 0);
            check(roll_ok, "%s:%d: matrix_to_euler at gimbal lock: roll %.17g, expected 0", path, r + 2, g[0]);
        } else if (kk == 2) { /* quaternion_to_matrix */
            ss_status st;
            const ss_status want = !strcmp(status, "ok") ? SS_OK : !strcmp(status, "not_unit") ? SS_ERROR_NOT_UNIT
                                                                                                : SS_ERROR_NOT_FINITE;
            for (k = 0; k < 9; ++k) got[k] = (ss_real)42.0;
            st = ss_matrix_from_quaternion(in_r, got);
            check(st == want, "%s:%d: ss_matrix_from_quaternion status %d, expected %d (%s)", path, r + 2, (int)st,
                  (int)want, status);
            if (want == SS_OK) {
                for (k = 0; k < 9; ++k) worst_add(&w[2], fabs((double)got[k] - out[k]), r + 2, k);
            } else {
                for (k = 0; k < 9 && got[k] == (ss_real)42.0; ++k) {
                }
                check(k == 9, "%s:%d: rejected quaternion still wrote the matrix", path, r + 2);
            }
        } else if (kk == 3) { /* matrix_to_quaternion, w >= 0; at w = 0 the sign is free */
            double d_plus = 0.0, d_minus = 0.0;
            ss_quaternion_from_matrix(in_r, got);
            for (k = 0; k < 4; ++k) {
                d_plus = fmax(d_plus, fabs((double)got[k] - out[k]));
                d_minus = fmax(d_minus, fabs((double)got[k] + out[k]));
            }
            worst_add(&w[3], fabs(out[0]) < 1e-6 ? fmin(d_plus, d_minus) : d_plus, r + 2, 0);
            check(got[0] >= 0, "%s:%d: ss_quaternion_from_matrix gave w = %g < 0", path, r + 2, (double)got[0]);
        } else if (kk == 4) { /* joint_to_matrix */
            ss_status st = ss_matrix_from_joint(order, in_r[0], in_r[1], got);
            check(st == SS_OK, "%s:%d: ss_matrix_from_joint status %d", path, r + 2, (int)st);
            for (k = 0; k < 9; ++k) worst_add(&w[4], fabs((double)got[k] - out[k]), r + 2, k);
        } else { /* joint_from_matrix */
            ss_joint j;
            ss_status st = ss_joint_from_matrix(order, in_r, &j, NULL);
            check(st == SS_OK, "%s:%d: ss_joint_from_matrix status %d", path, r + 2, (int)st);
            worst_add(&w[5], fabs(wrap180((double)j.theta_x_deg - out[0])), r + 2, 0);
            worst_add(&w[5], fabs(wrap180((double)j.theta_y_deg - out[1])), r + 2, 1);
            worst_add(&w[5], fabs((double)j.twist_deg - out[2]), r + 2, 2);
        }
    }
    for (k = 0; k < 6; ++k) {
        char what[128];
        const int angles = k == 1 || k == 5;
        snprintf(what, sizeof what, "math_vectors %s (%d rows; item = line)", kinds[k], rows[k]);
        check(rows[k] > 0, "math_vectors: no %s rows", kinds[k]);
        check_worst(what, &w[k], angles ? MV_TOL_DEG : MV_TOL_ENTRY);
        printf("info [%s] math_vectors %-22s %3d rows, max error %.2e %s\n", BUILD_NAME, kinds[k], rows[k], w[k].max,
               angles ? "deg" : "");
    }
    vec_csv_free(&t);
}

/* ------------------------------------------------------------------ robot settings and status codes */

static void test_robot_errors(void) {
    ss_robot robot, copy;
    ss_robot_settings s = ss_robot_settings_default;
    ss_status st;
    const ss_real nan_r = (ss_real)NAN, inf_r = (ss_real)INFINITY;
    check(s.modules == 4 && s.d1_mm == 25 && s.d2_mm == 25 && s.joint_order == SS_JOINT_ORDER_YX,
          "ss_robot_settings_default is the n = 4 prototype");
    check(ss_robot_initialise(&robot, &s) == SS_OK, "initialise default settings");
    check(ss_robot_initialise(NULL, &s) == SS_ERROR_ARGUMENT, "initialise NULL robot -> SS_ERROR_ARGUMENT");
    check(ss_robot_initialise(&robot, NULL) == SS_ERROR_ARGUMENT, "initialise NULL settings -> SS_ERROR_ARGUMENT");
#define EXPECT_INIT(field_change, want, label)                                                                  \
    do {                                                                                                        \
        s = ss_robot_settings_default;                                                                          \
        field_change;                                                                                           \
        st = ss_robot_initialise(&robot, &s);                                                                   \
        check(st == (want), "ss_robot_initialise %s: status %d (%s), expected %d", label, (int)st,              \
              ss_status_string(st), (int)(want));                                                               \
    } while (0)
    EXPECT_INIT(s.modules = 0, SS_ERROR_RANGE, "modules = 0");
    EXPECT_INIT(s.modules = -3, SS_ERROR_RANGE, "modules = -3");
    EXPECT_INIT(s.modules = SS_MAX_MODULES + 1, SS_ERROR_RANGE, "modules = SS_MAX_MODULES + 1");
    EXPECT_INIT(s.modules = SS_MAX_MODULES, SS_OK, "modules = SS_MAX_MODULES");
    EXPECT_INIT(s.modules = 1, SS_OK, "modules = 1");
    EXPECT_INIT(s.d1_mm = -1, SS_ERROR_RANGE, "d1_mm = -1");
    EXPECT_INIT(s.d2_mm = (ss_real)-1e-9, SS_ERROR_RANGE, "d2_mm = -1e-9");
    EXPECT_INIT((s.d1_mm = 0, s.d2_mm = 0), SS_OK, "d1_mm = d2_mm = 0");
    EXPECT_INIT(s.d1_mm = nan_r, SS_ERROR_NOT_FINITE, "d1_mm = NaN");
    EXPECT_INIT(s.d2_mm = inf_r, SS_ERROR_NOT_FINITE, "d2_mm = inf");
    EXPECT_INIT(s.tool_xyz_mm[2] = nan_r, SS_ERROR_NOT_FINITE, "tool_xyz_mm = NaN");
    EXPECT_INIT(s.tool_rpy_deg[0] = -inf_r, SS_ERROR_NOT_FINITE, "tool_rpy_deg = -inf");
    EXPECT_INIT(s.tool_xyz_mm[0] = -100, SS_OK, "tool_xyz_mm negative (allowed)");
    EXPECT_INIT(s.joint_order = (ss_joint_order)7, SS_ERROR_ARGUMENT, "joint_order = 7");
#undef EXPECT_INIT

    s = ss_robot_settings_default;
    check(ss_robot_initialise(&robot, &s) == SS_OK, "initialise for set_module");
#define EXPECT_SET(module, d1, d2, want, label)                                                                 \
    do {                                                                                                        \
        copy = robot;                                                                                           \
        st = ss_robot_set_module(&robot, module, d1, d2);                                                       \
        check(st == (want), "ss_robot_set_module %s: status %d (%s), expected %d", label, (int)st,              \
              ss_status_string(st), (int)(want));                                                               \
        if ((want) != SS_OK)                                                                                    \
            check(memcmp(&copy, &robot, sizeof robot) == 0, "ss_robot_set_module %s left the robot changed", label); \
    } while (0)
    EXPECT_SET(0, 10, 10, SS_ERROR_ARGUMENT, "module 0");
    EXPECT_SET(5, 10, 10, SS_ERROR_ARGUMENT, "module n + 1");
    EXPECT_SET(-1, 10, 10, SS_ERROR_ARGUMENT, "module -1");
    EXPECT_SET(2, -1, 10, SS_ERROR_RANGE, "d1_mm = -1");
    EXPECT_SET(2, 10, -0.5, SS_ERROR_RANGE, "d2_mm = -0.5");
    EXPECT_SET(2, nan_r, 10, SS_ERROR_NOT_FINITE, "d1_mm = NaN");
    EXPECT_SET(2, 10, inf_r, SS_ERROR_NOT_FINITE, "d2_mm = inf");
    EXPECT_SET(4, 12, 13, SS_OK, "module n");
#undef EXPECT_SET
    check(robot.d1_mm[3] == 12 && robot.d2_mm[3] == 13 && robot.d1_mm[2] == 25, "set_module stores module 4's lengths only");
    check(ss_robot_set_module(NULL, 1, 1, 1) == SS_ERROR_ARGUMENT, "set_module NULL robot -> SS_ERROR_ARGUMENT");

    {
        const ss_status all[5] = {SS_OK, SS_ERROR_ARGUMENT, SS_ERROR_NOT_FINITE, SS_ERROR_NOT_UNIT, SS_ERROR_RANGE};
        int i, j, distinct = 1;
        for (i = 0; i < 5; ++i)
            for (j = 0; j < i; ++j) distinct &= strcmp(ss_status_string(all[i]), ss_status_string(all[j])) != 0;
        check(distinct && ss_status_string((ss_status)99) != NULL, "ss_status_string: distinct texts, never NULL");
    }
}

/* ------------------------------------------------------------------ failures in the pipeline */

static void test_pipeline_errors(void) {
    enum { N = 3, B = N + 1, T = 6 };
    ss_robot robot;
    ss_robot_settings s = ss_robot_settings_default;
    ss_real euler[T][B][3], quat[T][B][4], joint_in[T][N][2];
    ss_real joint[T][N][2], twist[T][N], xyz[T][B][3], rpy[T][B][3];
    ss_real ref_joint[T][N][2], ref_xyz[T][B][3];
    ss_shape out = {&joint[0][0][0], &twist[0][0], &xyz[0][0][0], NULL, &rpy[0][0][0]};
    ss_shape ref_out = {&ref_joint[0][0][0], NULL, &ref_xyz[0][0][0], NULL, NULL};
    ss_shape no_joint = out;
    size_t failed;
    ss_status st;
    int f, i, k, same;
    s.modules = N;
    ss_robot_initialise(&robot, &s);
    for (f = 0; f < T; ++f)
        for (i = 0; i < B; ++i) {
            double rpy_d[3], m[9];
            ss_real m_r[9];
            rpy_d[0] = uniform(-50, 50);
            rpy_d[1] = uniform(-50, 50);
            rpy_d[2] = uniform(-180, 180);
            for (k = 0; k < 3; ++k) euler[f][i][k] = (ss_real)rpy_d[k];
            rot_from_euler_d(rpy_d, m);
            to_real(m, m_r, 9);
            ss_quaternion_from_matrix(m_r, quat[f][i]);
            if (i < N) {
                joint_in[f][i][0] = (ss_real)uniform(-60, 60);
                joint_in[f][i][1] = (ss_real)uniform(-60, 60);
            }
        }
    st = ss_shape_from_euler_batch(&robot, T, &euler[0][0][0], &ref_out, &failed);
    check(st == SS_OK && failed == T, "reference batch: status %d failed_frame %lu", (int)st, (unsigned long)failed);

    /* NaN / inf in an angle */
    euler[0][2][1] = (ss_real)NAN;
    st = ss_shape_from_euler(&robot, &euler[0][0][0], &out);
    check(st == SS_ERROR_NOT_FINITE, "ss_shape_from_euler with a NaN pitch: status %d, expected SS_ERROR_NOT_FINITE", (int)st);
    euler[0][2][1] = 0;
    euler[0][0][2] = (ss_real)INFINITY;
    st = ss_shape_from_euler(&robot, &euler[0][0][0], &out);
    check(st == SS_ERROR_NOT_FINITE, "ss_shape_from_euler with an infinite yaw of sensor 0: status %d", (int)st);
    euler[0][0][2] = 0;
    st = ss_shape_from_euler_batch(&robot, T, &euler[0][0][0], &ref_out, &failed); /* frame 0 changed: recompute */
    check(st == SS_OK, "reference batch again: status %d", (int)st);

    euler[3][N][0] = (ss_real)NAN; /* frame 3, last sensor's roll */
    fill_nan(&joint[0][0][0], (size_t)T * N * 2);
    fill_nan(&xyz[0][0][0], (size_t)T * B * 3);
    st = ss_shape_from_euler_batch(&robot, T, &euler[0][0][0], &out, &failed);
    check(st == SS_ERROR_NOT_FINITE && failed == 3,
          "ss_shape_from_euler_batch with NaN in frame 3: status %d failed_frame %lu, expected %d and 3", (int)st,
          (unsigned long)failed, (int)SS_ERROR_NOT_FINITE);
    same = memcmp(joint, ref_joint, sizeof(ss_real) * 3 * N * 2) == 0 && memcmp(xyz, ref_xyz, sizeof(ss_real) * 3 * B * 3) == 0;
    check(same, "ss_shape_from_euler_batch: frames 0..2 before the failure are complete");
    euler[3][N][0] = 0;

    /* quaternions: NaN, zero, far from unit */
    {
        ss_real keep[4];
        memcpy(keep, quat[4][1], sizeof keep);
        quat[4][1][0] = 0, quat[4][1][1] = 0, quat[4][1][2] = 0, quat[4][1][3] = 0;
        st = ss_shape_from_quaternion(&robot, &quat[4][0][0], &out);
        check(st == SS_ERROR_NOT_UNIT, "ss_shape_from_quaternion with a zero quaternion: status %d, expected %d",
              (int)st, (int)SS_ERROR_NOT_UNIT);
        st = ss_shape_from_quaternion_batch(&robot, T, &quat[0][0][0], &out, &failed);
        check(st == SS_ERROR_NOT_UNIT && failed == 4, "ss_shape_from_quaternion_batch with a zero quaternion in frame 4: status %d failed_frame %lu",
              (int)st, (unsigned long)failed);
        for (k = 0; k < 4; ++k) quat[4][1][k] = keep[k] * 3;
        st = ss_shape_from_quaternion(&robot, &quat[4][0][0], &out);
        check(st == SS_ERROR_NOT_UNIT, "ss_shape_from_quaternion with |q| = 3: status %d", (int)st);
        quat[4][1][2] = (ss_real)NAN;
        st = ss_shape_from_quaternion(&robot, &quat[4][0][0], &out);
        check(st == SS_ERROR_NOT_FINITE, "ss_shape_from_quaternion with NaN: status %d", (int)st);
        memcpy(quat[4][1], keep, sizeof keep);
        st = ss_shape_from_quaternion_batch(&robot, T, &quat[0][0][0], &out, &failed);
        check(st == SS_OK && failed == T, "ss_shape_from_quaternion_batch restored: status %d failed %lu", (int)st,
              (unsigned long)failed);
    }

    /* forward: NaN joint angle, batch index, aliasing joint_deg */
    joint_in[2][1][1] = (ss_real)NAN;
    st = ss_forward(&robot, &joint_in[2][0][0], &out);
    check(st == SS_ERROR_NOT_FINITE, "ss_forward with a NaN joint angle: status %d", (int)st);
    st = ss_forward_batch(&robot, T, &joint_in[0][0][0], &out, &failed);
    check(st == SS_ERROR_NOT_FINITE && failed == 2, "ss_forward_batch with NaN in frame 2: status %d failed_frame %lu",
          (int)st, (unsigned long)failed);
    joint_in[2][1][1] = 10;
    {
        ss_real j_alias[N][2], xyz_a[B][3], xyz_b[B][3];
        ss_shape a = {&j_alias[0][0], NULL, &xyz_a[0][0], NULL, NULL};
        ss_shape bsh = {&joint[0][0][0], NULL, &xyz_b[0][0], NULL, NULL};
        memcpy(j_alias, joint_in[2], sizeof j_alias);
        st = ss_forward(&robot, &j_alias[0][0], &a); /* out->joint_deg is the input itself */
        check(st == SS_OK && ss_forward(&robot, &joint_in[2][0][0], &bsh) == SS_OK &&
                  memcmp(j_alias, joint_in[2], sizeof j_alias) == 0 && memcmp(xyz_a, xyz_b, sizeof xyz_a) == 0,
              "ss_forward with out->joint_deg == joint_deg: same poses, angles intact");
    }

    /* NULL arguments */
    no_joint.joint_deg = NULL;
    check(ss_shape_from_euler(&robot, &euler[0][0][0], &no_joint) == SS_ERROR_ARGUMENT,
          "ss_shape_from_euler with out->joint_deg NULL -> SS_ERROR_ARGUMENT");
    check(ss_shape_from_euler(NULL, &euler[0][0][0], &out) == SS_ERROR_ARGUMENT, "ss_shape_from_euler NULL robot");
    check(ss_shape_from_euler(&robot, NULL, &out) == SS_ERROR_ARGUMENT, "ss_shape_from_euler NULL input");
    check(ss_shape_from_euler(&robot, &euler[0][0][0], NULL) == SS_ERROR_ARGUMENT, "ss_shape_from_euler NULL out");
    st = ss_shape_from_euler_batch(&robot, T, NULL, &out, &failed);
    check(st == SS_ERROR_ARGUMENT && failed == 0, "ss_shape_from_euler_batch NULL input: status %d failed %lu",
          (int)st, (unsigned long)failed);
    st = ss_shape_from_euler_batch(&robot, 0, &euler[0][0][0], &out, &failed);
    check(st == SS_OK && failed == 0, "ss_shape_from_euler_batch of 0 frames: status %d failed %lu", (int)st,
          (unsigned long)failed);
    check(ss_forward(&robot, NULL, &out) == SS_ERROR_ARGUMENT, "ss_forward NULL joint_deg");
    {
        ss_real m[9];
        ss_joint jj;
        check(ss_matrix_from_joint((ss_joint_order)5, 0, 0, m) == SS_ERROR_ARGUMENT, "ss_matrix_from_joint bad order");
        check(ss_matrix_from_joint(SS_JOINT_ORDER_XY, (ss_real)NAN, 0, m) == SS_ERROR_NOT_FINITE,
              "ss_matrix_from_joint NaN -> SS_ERROR_NOT_FINITE");
        check(ss_joint_from_matrix(SS_JOINT_ORDER_YX, NULL, &jj, NULL) == SS_ERROR_ARGUMENT, "ss_joint_from_matrix NULL");
        ss_matrix_from_joint(SS_JOINT_ORDER_YX, 0, 0, m);
        check(ss_joint_from_matrix((ss_joint_order)5, m, &jj, NULL) == SS_ERROR_ARGUMENT, "ss_joint_from_matrix bad order");
    }
}

/* ------------------------------------------------------------------ rotations */

static void test_quaternions(void) {
    int trial, k, equal = 1, sign_bad = 0;
    worst wn, wr, wo;
#ifdef SS_USE_FLOAT
    const double tol = 4e-7;
#else
    const double tol = 1e-15;
#endif
    worst_init(&wn);
    worst_init(&wr);
    worst_init(&wo);
    /* q and -q: the same matrix, bit for bit (every product has two negated factors) */
    for (trial = 0; trial < 20000; ++trial) {
        ss_real q[4], nq[4], m1[9], m2[9], m3[9], q2[4], near_q[4];
        double norm = 0, d_plus = 0, d_minus = 0;
        double scale;
        for (k = 0; k < 4; ++k) {
            double v = uniform(-1, 1);
            q[k] = (ss_real)v;
            norm += (double)q[k] * (double)q[k];
        }
        if (norm < 0.05) continue;
        for (k = 0; k < 4; ++k) q[k] = (ss_real)((double)q[k] / sqrt(norm));
        for (k = 0; k < 4; ++k) nq[k] = -q[k];
        if (ss_matrix_from_quaternion(q, m1) != SS_OK || ss_matrix_from_quaternion(nq, m2) != SS_OK) {
            equal = 0;
            continue;
        }
        for (k = 0; k < 9; ++k) equal &= m1[k] == m2[k];

        /* near-unit quaternions are normalised: scaled by up to 1 +- 0.09, same matrix */
        scale = 1.0 + uniform(-0.09, 0.09);
        for (k = 0; k < 4; ++k) near_q[k] = (ss_real)((double)q[k] * scale);
        if (ss_matrix_from_quaternion(near_q, m3) != SS_OK) {
            check(0, "ss_matrix_from_quaternion rejected |q| = %.4f", scale);
            continue;
        }
        for (k = 0; k < 9; ++k) worst_add(&wn, fabs((double)m3[k] - (double)m1[k]), trial, k);
        { /* orthonormality of the normalised result: m3 m3^T = I */
            double md[9], mt[9], p[9];
            int i, j;
            to_d(m3, md, 9);
            for (i = 0; i < 3; ++i)
                for (j = 0; j < 3; ++j) mt[3 * i + j] = md[3 * j + i];
            mul_d(md, mt, p);
            for (i = 0; i < 9; ++i) worst_add(&wo, fabs(p[i] - (i % 4 == 0 ? 1.0 : 0.0)), trial, i);
        }

        /* matrix -> quaternion -> the same quaternion up to sign, with w >= 0 */
        ss_quaternion_from_matrix(m1, q2);
        if (q2[0] < 0) ++sign_bad;
        for (k = 0; k < 4; ++k) {
            d_plus = fmax(d_plus, fabs((double)q2[k] - (double)q[k]));
            d_minus = fmax(d_minus, fabs((double)q2[k] + (double)q[k]));
        }
        worst_add(&wr, fmin(d_plus, d_minus), trial, 0);
    }
    check(equal, "ss_matrix_from_quaternion: q and -q give bit-identical matrices");
    check_worst("ss_matrix_from_quaternion: near-unit q normalised (matrix entries vs unit q)", &wn, 8 * tol);
    check_worst("ss_matrix_from_quaternion: near-unit q gives an orthonormal matrix (|M M^T - I|)", &wo, 8 * tol);
    check_worst("ss_quaternion_from_matrix round trip (up to sign)", &wr, 8 * tol);
    check(sign_bad == 0, "ss_quaternion_from_matrix: %d results with w < 0", sign_bad);

    /* every branch of the pivot, including half turns (w = 0) */
    {
        static const double turns[][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}, {0, 0.6, 0.8, 0},
                                          {0, 0, 0.6, -0.8}, {0.01, -0.99995, 0, 0}, {1e-9, 0, 0, 1}};
        worst wt;
        worst_init(&wt);
        for (trial = 0; trial < (int)(sizeof turns / sizeof turns[0]); ++trial) {
            ss_real q[4], m[9], q2[4];
            double norm = 0, d_plus = 0, d_minus = 0;
            for (k = 0; k < 4; ++k) norm += turns[trial][k] * turns[trial][k];
            for (k = 0; k < 4; ++k) q[k] = (ss_real)(turns[trial][k] / sqrt(norm));
            ss_matrix_from_quaternion(q, m);
            ss_quaternion_from_matrix(m, q2);
            for (k = 0; k < 4; ++k) {
                d_plus = fmax(d_plus, fabs((double)q2[k] - (double)q[k]));
                d_minus = fmax(d_minus, fabs((double)q2[k] + (double)q[k]));
            }
            worst_add(&wt, fmin(d_plus, d_minus), trial, 0);
            check(q2[0] >= 0, "ss_quaternion_from_matrix half turn %d: w = %g", trial, (double)q2[0]);
        }
        check_worst("ss_quaternion_from_matrix on half turns and axis-aligned rotations", &wt, 8 * tol);
    }

    /* rejected quaternions leave the matrix untouched */
    {
        static const double bad[][4] = {{0, 0, 0, 0}, {2, 0, 0, 0}, {0.5, 0, 0, 0}, {0, 0.7, 0.7, 0.7}, {1e-30, 0, 0, 0}};
        for (trial = 0; trial < 5; ++trial) {
            ss_real q[4], m[9];
            ss_status st;
            int untouched = 1;
            for (k = 0; k < 4; ++k) q[k] = (ss_real)bad[trial][k];
            for (k = 0; k < 9; ++k) m[k] = 7;
            st = ss_matrix_from_quaternion(q, m);
            for (k = 0; k < 9; ++k) untouched &= m[k] == 7;
            check(st == SS_ERROR_NOT_UNIT && untouched, "ss_matrix_from_quaternion(%g, %g, %g, %g): status %d, untouched %d",
                  bad[trial][0], bad[trial][1], bad[trial][2], bad[trial][3], (int)st, untouched);
        }
    }
}

/* Euler angles at and near gimbal lock; the documented output ranges. */
static void test_gimbal(void) {
    int trial, k, finite = 1, roll_zero = 1;
    worst wp, wm;
#ifdef SS_USE_FLOAT
    const double tol_deg = 2e-3, tol_m = 2e-6;
#else
    const double tol_deg = 1e-12, tol_m = 1e-15;
#endif
    worst_init(&wp);
    worst_init(&wm);
    for (trial = 0; trial < 2000; ++trial) {
        ss_real rpy[3], m[9], out[3];
        double od[3], md[9], mo[9];
        const double pitch = trial % 2 ? 90.0 : -90.0;
        rpy[0] = (ss_real)uniform(-180, 180);
        rpy[1] = (ss_real)pitch;
        rpy[2] = (ss_real)uniform(-180, 180);
        ss_matrix_from_euler_deg(rpy, m);
        ss_euler_deg_from_matrix(m, out);
        to_d(out, od, 3);
        to_d(m, md, 9);
        for (k = 0; k < 3; ++k) finite &= isfinite(od[k]) != 0;
        roll_zero &= out[0] == 0;
        worst_add(&wp, fabs(od[1] - pitch), trial, 1);
        rot_from_euler_d(od, mo);
        for (k = 0; k < 9; ++k) worst_add(&wm, fabs(mo[k] - md[k]), trial, k);
    }
    check(finite, "gimbal lock: Euler angles finite");
    check(roll_zero, "gimbal lock: roll = 0 (the documented convention)");
    check_worst("gimbal lock: pitch = +-90", &wp, tol_deg);
    check_worst("gimbal lock: the Euler angles still describe the matrix", &wm, 8 * tol_m);

    /* exact integer matrices at pitch +-90 and degenerate but finite matrices stay finite */
    {
        static const double mats[][9] = {{0, 0, 1, 0, 1, 0, -1, 0, 0},  {0, 0, -1, 0, 1, 0, 1, 0, 0},
                                         {0, -1, 0, 0, 0, -1, 1, 0, 0}, {0, 1, 0, -1, 0, 0, 0, 0, 1},
                                         {0, 0, 0, 0, 0, 0, 0, 0, 0},   {1, 1, 1, 1, 1, 1, 1, 1, 1},
                                         {0, 0, 0, 0, 0, 0, -1, 0, 0},  {1e300, 0, 0, 0, 1e-300, 0, 0, 0, -1e300}};
        for (trial = 0; trial < (int)(sizeof mats / sizeof mats[0]); ++trial) {
            ss_real m[9], out[3];
            int ok = 1;
            for (k = 0; k < 9; ++k) m[k] = (ss_real)mats[trial][k];
            ss_euler_deg_from_matrix(m, out);
            for (k = 0; k < 3; ++k) ok &= isfinite((double)out[k]) != 0;
            check(ok, "ss_euler_deg_from_matrix of finite matrix %d: (%g, %g, %g) must be finite", trial,
                  (double)out[0], (double)out[1], (double)out[2]);
            if (trial < 3) {
                check(out[0] == 0 && fabs(fabs((double)out[1]) - 90.0) <= tol_deg,
                      "exact gimbal matrix %d: roll %g, pitch %g", trial, (double)out[0], (double)out[1]);
            }
        }
    }

    /* the pipeline: a platform at pitch 90 in P0 gives finite poses with roll 0 */
    {
        ss_robot robot;
        ss_robot_settings s = ss_robot_settings_default;
        ss_real euler[3][3] = {{0, 0, 30}, {0, 90, 30}, {0, 90, 75}}, joint[2][2], xyz[3][3], rpy[3][3];
        ss_shape out = {&joint[0][0], NULL, &xyz[0][0], NULL, &rpy[0][0]};
        int ok = 1;
        s.modules = 2;
        ss_robot_initialise(&robot, &s);
        check(ss_shape_from_euler(&robot, &euler[0][0], &out) == SS_OK, "gimbal pipeline status");
        for (k = 0; k < 9; ++k) ok &= isfinite((double)(&xyz[0][0])[k]) && isfinite((double)(&rpy[0][0])[k]);
        check(ok, "gimbal pipeline: all poses finite");
        check(rpy[0][0] == 0 && rpy[1][0] == 0 && rpy[2][0] == 0, "gimbal pipeline: roll = 0 for P1, P2, G (got %g %g %g)",
              (double)rpy[0][0], (double)rpy[1][0], (double)rpy[2][0]);
        check(fabs((double)joint[0][1] - 90) <= tol_deg && fabs((double)joint[0][0]) <= tol_deg &&
                  fabs(wrap180((double)rpy[1][2] - 45)) <= tol_deg,
              "gimbal pipeline: joint 1 = (0, 90), P2's yaw 45 (got %g %g, %g)", (double)joint[0][0],
              (double)joint[0][1], (double)rpy[1][2]);
    }

    /*
     * Documented ranges: roll and yaw in (-180, 180], pitch in [-90, 90]. A half turn about z
     * or x with a negative-zero entry is where atan2(-0, -1) = -pi would give -180.
     */
    {
        static const double mats[][9] = {{-1, 0, 0, -0.0, -1, 0, 0, 0, 1},  /* yaw 180, r10 = -0 */
                                         {1, 0, 0, 0, -1, 0, 0, -0.0, -1}, /* roll 180, r21 = -0 */
                                         {-1, 0, 0, 0, -1, 0, 0, 0, 1}, {1, 0, 0, 0, -1, 0, 0, 0, -1}};
        for (trial = 0; trial < 4; ++trial) {
            ss_real m[9], out[3];
            for (k = 0; k < 9; ++k) m[k] = (ss_real)mats[trial][k];
            ss_euler_deg_from_matrix(m, out);
            check(out[0] > -180 && out[0] <= 180 && out[2] > -180 && out[2] <= 180 && out[1] >= -90 && out[1] <= 90,
                  "ss_euler_deg_from_matrix half turn %d: (%.17g, %.17g, %.17g) outside roll, yaw in (-180, 180]", trial,
                  (double)out[0], (double)out[1], (double)out[2]);
        }
    }
    /* ... and through the pipeline: a straight robot whose tool is turned by -180 deg */
    {
        static const double tool_rpy[2][3] = {{0, 0, -180}, {-180, 0, 0}};
        for (trial = 0; trial < 2; ++trial) {
            ss_robot robot;
            ss_robot_settings s = ss_robot_settings_default;
            ss_real joint[4][2], rpy[5][3];
            ss_shape out = {&joint[0][0], NULL, NULL, NULL, &rpy[0][0]};
            memset(joint, 0, sizeof joint);
            for (k = 0; k < 3; ++k) s.tool_rpy_deg[k] = (ss_real)tool_rpy[trial][k];
            ss_robot_initialise(&robot, &s);
            ss_forward(&robot, &joint[0][0], &out);
            check(rpy[4][0] > -180 && rpy[4][0] <= 180 && rpy[4][2] > -180 && rpy[4][2] <= 180,
                  "ss_forward, straight robot, tool_rpy_deg (%g, %g, %g): G rpy (%.17g, %.17g, %.17g) outside roll, "
                  "yaw in (-180, 180]", tool_rpy[trial][0], tool_rpy[trial][1], tool_rpy[trial][2], (double)rpy[4][0],
                  (double)rpy[4][1], (double)rpy[4][2]);
        }
    }
}

/*
 * The paper's Eq. 3 prints R_Pj * R_Pj-1^T: the relative rotation in world axes. With a
 * yawed base it gives wrong joint angles; ss_matrix_relative (R_Pj-1^T R_Pj) right ones.
 */
static void test_eq3_pitfall(void) {
    ss_real base[9], u[9], upper[9], rel[9], world_rel[9], base_t[9];
    ss_real rpy[3] = {0, 0, 90};
    ss_joint right, wrong;
    int i, j, trial, big_wrong = 0;
    worst wr, wa;
#ifdef SS_USE_FLOAT
    const double tol = 1e-3;
#else
    const double tol = 1e-9;
#endif
    ss_matrix_from_euler_deg(rpy, base);
    ss_matrix_from_joint(SS_JOINT_ORDER_YX, 30, 0, u); /* a pure theta_x bend */
    ss_matrix_multiply(base, u, upper);
    ss_matrix_relative(base, upper, rel);
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j) base_t[3 * i + j] = base[3 * j + i];
    ss_matrix_multiply(upper, base_t, world_rel);
    ss_joint_from_matrix(SS_JOINT_ORDER_YX, rel, &right, NULL);
    ss_joint_from_matrix(SS_JOINT_ORDER_YX, world_rel, &wrong, NULL);
    check(fabs((double)right.theta_x_deg - 30) <= tol && fabs((double)right.theta_y_deg) <= tol,
          "Eq. 3 pitfall: ss_matrix_relative gives (30, 0), got (%g, %g)", (double)right.theta_x_deg,
          (double)right.theta_y_deg);
    check(fabs((double)wrong.theta_x_deg) <= tol && fabs((double)wrong.theta_y_deg - 30) <= tol,
          "Eq. 3 pitfall: R_upper R_lower^T under a 90 deg yaw turns the x bend into (0, 30), got (%g, %g)",
          (double)wrong.theta_x_deg, (double)wrong.theta_y_deg);

    worst_init(&wr);
    worst_init(&wa);
    for (trial = 0; trial < 2000; ++trial) {
        double b_rpy[3], bd[9], ud[9], up[9];
        const double tx = uniform(-60, 60), ty = uniform(-60, 60);
        const int aligned = trial % 10 == 0; /* base aligned with the world: both agree */
        b_rpy[0] = aligned ? 0 : uniform(-30, 30);
        b_rpy[1] = aligned ? 0 : uniform(-30, 30);
        b_rpy[2] = aligned ? 0 : uniform(-180, 180);
        rot_from_euler_d(b_rpy, bd);
        relative_d(SS_JOINT_ORDER_YX, tx, ty, 0, ud);
        mul_d(bd, ud, up);
        to_real(bd, base, 9);
        to_real(up, upper, 9);
        ss_matrix_relative(base, upper, rel);
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 3; ++j) base_t[3 * i + j] = base[3 * j + i];
        ss_matrix_multiply(upper, base_t, world_rel);
        ss_joint_from_matrix(SS_JOINT_ORDER_YX, rel, &right, NULL);
        ss_joint_from_matrix(SS_JOINT_ORDER_YX, world_rel, &wrong, NULL);
        worst_add(&wr, fmax(fabs((double)right.theta_x_deg - tx), fabs((double)right.theta_y_deg - ty)), trial, 0);
        if (aligned) {
            worst_add(&wa, fmax(fabs((double)wrong.theta_x_deg - tx), fabs((double)wrong.theta_y_deg - ty)), trial, 0);
        } else if (fmax(fabs((double)wrong.theta_x_deg - tx), fabs((double)wrong.theta_y_deg - ty)) > 5.0) {
            ++big_wrong;
        }
    }
    check_worst("Eq. 3 pitfall: ss_matrix_relative joint angles under random bases", &wr, tol);
    check_worst("Eq. 3 pitfall: with the base aligned to the world both forms agree", &wa, tol);
    check(big_wrong > 1500, "Eq. 3 pitfall: the world-frame form is off by > 5 deg in %d of 1800 tilted/yawed trials",
          big_wrong);
}

/*
 * The extracted U-joint rotation is the nearest one: its geodesic distance to R is |twist|,
 * and no perturbation of (theta_x, theta_y) gets closer.
 */
static void test_nearest_u_joint(void) {
    static const double radii_deg[] = {1e-3, 1e-2, 0.1, 1.0, 5.0};
    int order_i, trial, d, ri, k;
#ifdef SS_USE_FLOAT
    const double tol = 2e-4; /* deg: geodesic distances from float matrices */
#else
    const double tol = 1e-9;
#endif
    for (order_i = 0; order_i < 2; ++order_i) {
        const ss_joint_order order = order_i ? SS_JOINT_ORDER_XY : SS_JOINT_ORDER_YX;
        worst wang, wdist, wnear, wclose;
        long closer = 0, probes = 0;
        char what[128];
        worst_init(&wang);
        worst_init(&wdist);
        worst_init(&wnear);
        worst_init(&wclose);
        for (trial = 0; trial < 3000; ++trial) {
            const double tx = uniform(-80, 80), ty = uniform(-80, 80);
            const double tw = trial % 5 == 0 ? 0.0 : uniform(-60, 60);
            double rd[9], nd[9], ud[9];
            ss_real r[9], nearest[9], u[9];
            ss_joint j;
            double dist, base_dist;
            relative_d(order, tx, ty, tw, rd);
            to_real(rd, r, 9);
            to_d(r, rd, 9); /* the rotation the core actually sees */
            ss_joint_from_matrix(order, r, &j, nearest);
            worst_add(&wang, fmax(fmax(fabs((double)j.theta_x_deg - tx), fabs((double)j.theta_y_deg - ty)),
                                  fabs((double)j.twist_deg - tw)), trial, 0);
            ss_matrix_from_joint(order, j.theta_x_deg, j.theta_y_deg, u);
            for (k = 0; k < 9; ++k) worst_add(&wnear, fabs((double)u[k] - (double)nearest[k]), trial, k);
            to_d(nearest, nd, 9);
            base_dist = geodesic_deg_d(nd, rd);
            worst_add(&wdist, fabs(base_dist - fabs((double)j.twist_deg)), trial, 0);
            for (ri = 0; ri < (int)(sizeof radii_deg / sizeof radii_deg[0]); ++ri) {
                for (d = 0; d < 16; ++d) {
                    const double phi = 2 * PI_D * d / 16;
                    ss_matrix_from_joint(order, (ss_real)((double)j.theta_x_deg + radii_deg[ri] * cos(phi)),
                                         (ss_real)((double)j.theta_y_deg + radii_deg[ri] * sin(phi)), u);
                    to_d(u, ud, 9);
                    dist = geodesic_deg_d(ud, rd);
                    ++probes;
                    if (dist < fabs((double)j.twist_deg) - tol) ++closer;
                    worst_add(&wclose, fabs((double)j.twist_deg) - dist, trial, d);
                }
            }
        }
        snprintf(what, sizeof what, "nearest U-joint (%s): extracted angles and twist = injected", order_i ? "xy" : "yx");
        check_worst(what, &wang, tol);
        snprintf(what, sizeof what, "nearest U-joint (%s): `nearest` output = ss_matrix_from_joint", order_i ? "xy" : "yx");
        check_worst(what, &wnear, tol);
        snprintf(what, sizeof what, "nearest U-joint (%s): geodesic distance to R = |twist|", order_i ? "xy" : "yx");
        check_worst(what, &wdist, tol);
        check(closer == 0,
              "nearest U-joint (%s): %ld of %ld perturbed U-joint rotations are closer to R than |twist| - %g deg "
              "(worst by %.3g deg)", order_i ? "xy" : "yx", closer, probes, tol, wclose.max);
    }
}

/* ------------------------------------------------------------------ private math (double build) */

#ifndef SS_USE_FLOAT
static double random_sign(void) { return (next_u64() & 1) ? 1.0 : -1.0; }

static double atan2_error(double y, double x) {
    const double got = ss_atan2(y, x), want = atan2(y, x);
    if (got != got || want != want) return (got != got) == (want != want) ? 0.0 : INFINITY;
    return fabs(got - want);
}

static void test_atan2(void) {
    long i;
    worst w[7];
    static const char *const what[7] = {"uniform in [-1, 1]^2", "magnitudes 2^-60..2^60", "ratio near tan(pi/8)",
                                        "ratio near 1 (pi/4)", "near the axes (quadrant boundaries)",
                                        "extreme and subnormal magnitudes", "zeros, infinities, NaN"};
    int k;
    for (k = 0; k < 7; ++k) worst_init(&w[k]);
    for (i = 0; i < 1000000; ++i) worst_add(&w[0], atan2_error(uniform(-1, 1), uniform(-1, 1)), (int)i, 0);
    for (i = 0; i < 1000000; ++i) {
        const double y = random_sign() * ldexp(uniform(0.5, 1), (int)uniform(-60, 61));
        const double x = random_sign() * ldexp(uniform(0.5, 1), (int)uniform(-60, 61));
        worst_add(&w[1], atan2_error(y, x), (int)i, 1);
    }
    for (i = 0; i < 500000; ++i) {
        const double x = random_sign() * uniform(1e-3, 1e3);
        const double y = random_sign() * fabs(x) * 0.41421356237309504880 * (1 + uniform(-1e-9, 1e-9) * (i % 2 ? 1 : 1e-6));
        worst_add(&w[2], atan2_error(i % 4 < 2 ? y : x, i % 4 < 2 ? x : y), (int)i, 2);
    }
    for (i = 0; i < 500000; ++i) {
        const double x = random_sign() * uniform(1e-3, 1e3);
        const double y = random_sign() * fabs(x) * (1 + uniform(-1e-9, 1e-9) * (i % 2 ? 1 : 1e-6));
        worst_add(&w[3], atan2_error(y, x), (int)i, 3);
    }
    for (i = 0; i < 500000; ++i) {
        const double big = random_sign() * uniform(0.5, 2);
        const double tiny = random_sign() * ldexp(uniform(0.5, 1), -(int)uniform(1, 1074));
        worst_add(&w[4], atan2_error(i % 2 ? tiny : big, i % 2 ? big : tiny), (int)i, 4);
    }
    for (i = 0; i < 500000; ++i) {
        const double y = random_sign() * ldexp(uniform(0.5, 1), (int)uniform(-1074, 1024));
        const double x = random_sign() * ldexp(uniform(0.5, 1), (int)uniform(-1074, 1024));
        worst_add(&w[5], atan2_error(y, x), (int)i, 5);
    }
    {
        static const double v[] = {0.0, -0.0, 1.0, -1.0, 1e-300, -1e-300, 5e-324, -5e-324, INFINITY, -INFINITY, NAN,
                                   DBL_MAX, -DBL_MAX};
        const int nv = (int)(sizeof v / sizeof v[0]);
        int a, b2;
        for (a = 0; a < nv; ++a)
            for (b2 = 0; b2 < nv; ++b2) worst_add(&w[6], atan2_error(v[a], v[b2]), a, b2);
    }
    for (k = 0; k < 7; ++k) {
        char label[128];
        snprintf(label, sizeof label, "ss_atan2 vs libm atan2, %s (radians)", what[k]);
        check_worst(label, &w[k], 1e-15);
        printf("info [%s] ss_atan2 %-38s max error %.3g rad\n", BUILD_NAME, what[k], w[k].max);
    }
    { /* three at once with one shared division (ss_atan2_3, what the pipeline uses) */
        worst w3[3];
        static const char *const what3[3] = {"uniform in [-1, 1]^2", "magnitudes 2^-400..2^400", "zeros, tiny, one of each"};
        for (k = 0; k < 3; ++k) worst_init(&w3[k]);
        for (i = 0; i < 3000000; ++i) {
            const int kind = (int)(i % 3);
            double y[3], x[3], r[3];
            int j;
            for (j = 0; j < 3; ++j) {
                if (kind == 0) y[j] = uniform(-1, 1), x[j] = uniform(-1, 1);
                if (kind == 1) y[j] = random_sign() * ldexp(uniform(0.5, 1), (int)uniform(-400, 401)),
                               x[j] = random_sign() * ldexp(uniform(0.5, 1), (int)uniform(-400, 401));
                if (kind == 2) {
                    const int pick = (int)(next_u64() % 4);
                    y[j] = pick == 0 ? 0.0 : pick == 1 ? 1e-320 : uniform(-1, 1);
                    x[j] = pick == 0 ? (next_u64() & 1 ? -0.0 : 0.0) : uniform(-1, 1);
                }
            }
            ss_atan2_3(y, x, r);
            for (j = 0; j < 3; ++j) {
                const double want = atan2(y[j], x[j]), err = fabs(r[j] - want);
                worst_add(&w3[kind], r[j] == want ? 0.0 : err, (int)i, j);
            }
        }
        for (k = 0; k < 3; ++k) {
            char label[128];
            snprintf(label, sizeof label, "ss_atan2_3 vs libm atan2, %s (radians)", what3[k]);
            check_worst(label, &w3[k], 1e-15);
            printf("info [%s] ss_atan2_3 %-36s max error %.3g rad\n", BUILD_NAME, what3[k], w3[k].max);
        }
    }
}

/* sin and cos of deg, nearly exact: reduce exactly in degrees, then long double. */
static void sincos_truth(double deg, double *s, double *c) {
    const long double pi_l = 3.141592653589793238462643383279502884L;
    const double r = remainder(deg, 360.0); /* exact */
    const long double x = (long double)r * (pi_l / 180.0L);
    *s = (double)sinl(x);
    *c = (double)cosl(x);
}

static double sincos_error(double deg) {
    double s, c, ts, tc;
    ss_sincos_deg(deg, &s, &c);
    sincos_truth(deg, &ts, &tc);
    return fmax(fabs(s - ts), fabs(c - tc));
}

/* The kernel as first written, with a long conversion for the quadrant: ss_sincos_deg must match it bit for bit. */
static void sincos_first_version(double deg, double *s, double *c) {
    static const double sc[6] = {1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6,
                                 -1.98412698295895385996e-4, 8.33333333332211858878e-3, -1.66666666666666307295e-1};
    static const double cc[6] = {-1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7,
                                 2.48015872888517045348e-5, -1.38888888888730564116e-3, 4.16666666666665929218e-2};
    const long k = (long)(deg * (1.0 / 90.0) + copysign(0.5, deg));
    const double r = deg - 90.0 * (double)k, x = r * 0.017453292519943295769236907684886, z = x * x;
    const double sr = x + x * z * (((((sc[0] * z + sc[1]) * z + sc[2]) * z + sc[3]) * z + sc[4]) * z + sc[5]);
    const double cr = 1.0 - 0.5 * z + z * z * (((((cc[0] * z + cc[1]) * z + cc[2]) * z + cc[3]) * z + cc[4]) * z + cc[5]);
    const int odd = (int)(k & 1);
    const double sign_s = 1.0 - (double)(k & 2), sign_c = 1.0 - (double)((k + 1) & 2);
    *s = sign_s * (odd ? cr : sr);
    *c = sign_c * (odd ? sr : cr);
}

static void test_sincos(void) {
    long i, differ = 0;
    int k, exact = 1;
    worst w[6];
    static const char *const what[6] = {"uniform |deg| <= 720", "near multiples of 45", "tiny and subnormal",
                                        "exact multiples of 15", "|deg| up to 1e6", "+-0"};
    for (k = 0; k < 6; ++k) worst_init(&w[k]);
    for (i = 0; i < 2000000; ++i) worst_add(&w[0], sincos_error(uniform(-720, 720)), (int)i, 0);
    for (i = 0; i < 1000000; ++i) {
        const double base = 45.0 * (double)(long)uniform(-16, 17);
        double deg = base + uniform(-1e-6, 1e-6) * (i % 3 == 0 ? 1e-8 : 1.0);
        if (i % 7 == 0) deg = nextafter(base, i % 2 ? 1e9 : -1e9);
        worst_add(&w[1], sincos_error(deg), (int)i, 1);
    }
    for (i = 0; i < 300000; ++i) worst_add(&w[2], sincos_error(random_sign() * ldexp(1.0, -(int)uniform(1, 1074))), (int)i, 2);
    for (k = -48; k <= 48; ++k) {
        const double deg = 15.0 * k;
        worst_add(&w[3], sincos_error(deg), k, 3);
        if (k % 6 == 0) { /* multiples of 90: exact zeros and ones */
            double s, c;
            ss_sincos_deg(deg, &s, &c);
            exact &= (s == 0.0 || fabs(s) == 1.0) && (c == 0.0 || fabs(c) == 1.0) && fabs(s) + fabs(c) == 1.0;
        }
    }
    for (i = 0; i < 700000; ++i) worst_add(&w[4], sincos_error(uniform(-1e6, 1e6)), (int)i, 4);
    {
        double s, c;
        ss_sincos_deg(-0.0, &s, &c);
        worst_add(&w[5], fmax(fabs(s), fabs(c - 1.0)), 0, 5); /* the sign of a zero sine is not compared */
        ss_sincos_deg(0.0, &s, &c);
        worst_add(&w[5], fmax(fabs(s), fabs(c - 1.0)), 1, 5);
    }
    for (k = 0; k < 6; ++k) {
        char label[96];
        snprintf(label, sizeof label, "ss_sincos_deg vs exact reduction + long double, %s", what[k]);
        check_worst(label, &w[k], 1e-15);
        printf("info [%s] ss_sincos_deg %-26s max error %.3g\n", BUILD_NAME, what[k], w[k].max);
    }
    check(exact, "ss_sincos_deg: multiples of 90 deg give exact zeros and ones");
    for (i = 0; i < 3000000; ++i) { /* the vectorisable rewrite rounds the quadrant exactly as before */
        double deg = i % 3 == 0 ? uniform(-1e6, 1e6) : i % 3 == 1 ? uniform(-720, 720) : 45.0 * (double)(long)uniform(-40, 41);
        double s, c, s0, c0;
        if (i % 5 == 0) deg = nextafter(deg, i % 2 ? 1e9 : -1e9);
        ss_sincos_deg(deg, &s, &c);
        sincos_first_version(deg, &s0, &c0);
        differ += memcmp(&s, &s0, sizeof s) != 0 || memcmp(&c, &c0, sizeof c) != 0;
    }
    check(differ == 0, "ss_sincos_deg bit-identical to its first version (long-converted quadrant): %ld of 3000000 differ",
          differ);
}
#endif

int main(void) {
    printf("snakesense core tests, %s build, testdata %s\n", BUILD_NAME, SS_TESTDATA_DIR);
    test_robot_errors();
    test_pipeline_errors();
    test_quaternions();
    test_gimbal();
    test_eq3_pitfall();
    test_nearest_u_joint();
    test_math_vectors();
    test_cases();
#ifndef SS_USE_FLOAT
    test_atan2();
    test_sincos();
#endif
    return check_summary();
}
