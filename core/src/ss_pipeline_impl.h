/*
 * Private: the stages of one pipeline block (see ss_pipeline.h). ss_pipeline.c includes this
 * file once per compiled variant, with SS_BLOCK_NAME (the function's name) and
 * SS_BLOCK_TARGET (its target attribute, or nothing) defined.
 *
 * Arrays are per block, structure of arrays, so that each stage's loop over items vectorises.
 * The per-item arithmetic is ss_items.h's, which the public per-step functions use too; the
 * loops call it with the branch-free kernels, and where an item hits one of their special cases
 * (an atan2 of two zeros, a sine of a huge angle) a scalar pass redoes it with the full functions.
 */

#ifndef SS_PIPELINE_ITEMS_DEFINED
#define SS_PIPELINE_ITEMS_DEFINED

#include "snakesense/ss_rotation.h"
#include "ss_items.h"
#include "ss_math.h"

/* Block arrays aligned to the widest vector's size. */
#if defined(__GNUC__) || defined(__clang__)
#define SS_ALIGNED __attribute__((aligned(64)))
#else
#define SS_ALIGNED
#endif

/* for (k = 0; k < lanes; ++k) in whole vectors, c the chunk: the inner loop's constant trip count
 * spares the vectoriser its remainder loops (code size, branches). */
#define SS_CHUNKS(c, k, lanes)                                                                   \
    for (size_t c = 0; c < (lanes); c += SS_PIPELINE_LANES)                                      \
        for (k = c; k < c + SS_PIPELINE_LANES; ++k)

/*
 * next = lo * J(k) (ss_matrix_multiply) without the product with J's structural zero (entry 3 for
 * "yx", 1 for "xy"): the same sums but for the sign of an exact zero, which no output tells apart
 * (core/tests/test_pipeline.c compares with the per-step functions).
 */
SS_ITEM void item_chain_yx(const ss_real lo[9], ss_real J[9][SS_PIPELINE_BLOCK], size_t k, ss_real next[9]) {
    int i;
    for (i = 0; i < 3; ++i) {
        const ss_real a0 = lo[3 * i], a1 = lo[3 * i + 1], a2 = lo[3 * i + 2];
        next[3 * i] = a0 * J[0][k] + a2 * J[6][k];
        next[3 * i + 1] = a0 * J[1][k] + a1 * J[4][k] + a2 * J[7][k];
        next[3 * i + 2] = a0 * J[2][k] + a1 * J[5][k] + a2 * J[8][k];
    }
}

SS_ITEM void item_chain_xy(const ss_real lo[9], ss_real J[9][SS_PIPELINE_BLOCK], size_t k, ss_real next[9]) {
    int i;
    for (i = 0; i < 3; ++i) {
        const ss_real a0 = lo[3 * i], a1 = lo[3 * i + 1], a2 = lo[3 * i + 2];
        next[3 * i] = a0 * J[0][k] + a1 * J[3][k] + a2 * J[6][k];
        next[3 * i + 1] = a1 * J[4][k] + a2 * J[7][k];
        next[3 * i + 2] = a0 * J[2][k] + a1 * J[5][k] + a2 * J[8][k];
    }
}

/* A placed body: position and matrix to out (where wanted), the entries its Euler angles need to E. */
SS_ITEM void item_place(const ss_shape *out, size_t body, const ss_real m[9], const ss_real p[3],
                        ss_real E[7][2 * SS_PIPELINE_BLOCK], size_t slot) {
    if (out->xyz_mm != NULL) {
        out->xyz_mm[3 * body] = p[0];
        out->xyz_mm[3 * body + 1] = p[1];
        out->xyz_mm[3 * body + 2] = p[2];
    }
    if (out->matrix != NULL) {
        int e;
        for (e = 0; e < 9; ++e) out->matrix[9 * body + e] = m[e];
    }
    E[0][slot] = m[0];
    E[1][slot] = m[1];
    E[2][slot] = m[3];
    E[3][slot] = m[4];
    E[4][slot] = m[6];
    E[5][slot] = m[7];
    E[6][slot] = m[8];
}

#endif /* SS_PIPELINE_ITEMS_DEFINED */

#if defined(__clang__)
#pragma clang fp contract(off) /* no fused multiply-adds: every variant rounds alike */
#endif

SS_BLOCK_TARGET size_t SS_BLOCK_NAME(SS_PIPELINE_VARIANT_ARGS) {
    /* R's items start one vector in (RO), so that stage 1's stores are aligned; the item before the
     * block sits just before them. */
    enum { K = SS_PIPELINE_BLOCK, RO = SS_PIPELINE_LANES, RS = SS_PIPELINE_BLOCK + SS_PIPELINE_LANES };
    const size_t n = (size_t)robot->modules, sensors = n + 1;
    const int joints_in = kind == SS_PIPELINE_JOINTS;
    const size_t per_frame = joints_in ? n : sensors;
    const ss_joint_order order = robot->joint_order;
    /* The vector loops run over whole vectors (chunks of SS_PIPELINE_LANES items), reading the
     * input in place but for the last, partial chunk: that comes from `tail`, padded with
     * harmless items (zero angles, identity rotations). */
    const size_t lanes = (count + SS_PIPELINE_LANES - 1) / SS_PIPELINE_LANES * SS_PIPELINE_LANES;
    const size_t whole = count / SS_PIPELINE_LANES * SS_PIPELINE_LANES;
    const size_t width = joints_in ? 2 : kind == SS_PIPELINE_EULER ? 3 : kind == SS_PIPELINE_QUATERNION ? 4 : 9;
    const size_t stride = RS;
    ss_real tail[9 * SS_PIPELINE_LANES];
    SS_ALIGNED ss_real R[9 * RS];     /* world_from_platform per item, column RO + k (RO - 1: the item before) */
    SS_ALIGNED ss_real J[9][K];       /* each item's joint rotation (the nearest U-joint), row-major entries */
    SS_ALIGNED ss_real ang[3][K];     /* theta_x, theta_y, twist of each item's joint, degrees */
    SS_ALIGNED ss_real E[7][2 * K];   /* entries 0, 1, 3, 4, 6, 7, 8 of each placed body's p0_from_body */
    SS_ALIGNED ss_real rpy[3][2 * K]; /* its Euler angles */
    size_t k, frame, index, bodies = 0, first_body = 0;
    ss_flag special = 0;

    if (whole < count) {
        static const ss_real pad[4][9] = {{0, 0, 0}, {1, 0, 0, 0}, {1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 0}};
        size_t e;
        for (k = 0; k < width * (count - whole); ++k) tail[k] = in[width * whole + k];
        for (k = count - whole; k < SS_PIPELINE_LANES; ++k)
            for (e = 0; e < width; ++e) tail[width * k + e] = pad[kind][e];
    }
/* for each chunk c of the input, src its first item's w values (a constant), k over its items;
 * the input of item k is src + w * (k - c). */
#define SS_INPUT_CHUNKS(c, src, w, k)                                                               \
    for (size_t c = 0; c < lanes; c += SS_PIPELINE_LANES)                                         \
        for (const ss_real *src = c < whole ? in + (w) * c : tail; src != NULL; src = NULL)        \
            for (k = c; k < c + SS_PIPELINE_LANES; ++k)

    /* ---- 1. sensor matrices (or, for forward kinematics, the joints' sines and cosines); checks ---- */
    if (!joints_in) {
        const ss_real lo = SS_C(1.0) - (ss_real)SS_QUATERNION_NORM_TOLERANCE;
        const ss_real hi = SS_C(1.0) + (ss_real)SS_QUATERNION_NORM_TOLERANCE;
        for (k = 0; k < 9; ++k) R[k * RS + RO - 1] = carry->world_from_prev[k];
        switch (kind) {
        case SS_PIPELINE_EULER: /* NaN and inf are among the sincos kernel's special cases */
            SS_INPUT_CHUNKS(c, src, 3, k) special |= item_matrix_from_euler(src + 3 * (k - c), R + RO + k, RS, SS_SINCOS_DEG_KERNEL);
            break;
        case SS_PIPELINE_QUATERNION:
            SS_INPUT_CHUNKS(c, src, 4, k) {
                const ss_real *q = src + 4 * (k - c);
                const ss_real n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
                special |= (ss_flag)(!(n2 >= lo * lo) | !(n2 <= hi * hi)); /* NaN fails too */
                item_matrix_from_quaternion(q, R + RO + k, RS);
            }
            break;
        default:
            SS_INPUT_CHUNKS(c, src, 9, k) {
                const ss_real *m = src + 9 * (k - c);
                int e;
                for (e = 0; e < 9; ++e) {
                    special |= (ss_flag)!SS_FINITE(m[e]);
                    SS_AT(R + RO + k, e) = m[e];
                }
            }
            break;
        }
        if (special) {
            ss_status st;
            const size_t bad = ss_pipeline_first_bad(kind, in, count, &st);
            if (bad < count) return bad; /* nothing written yet */
            if (kind == SS_PIPELINE_EULER) /* huge angles */
                for (k = 0; k < count; ++k) (void)item_matrix_from_euler(in + 3 * k, R + RO + k, RS, SS_SINCOS_DEG);
        }
        index = first_item % sensors;
        for (k = 0; k < count; ++k) { /* sensor mountings: world_from_platform = world_from_sensor * platform_from_sensor^T */
            if (robot->mounted[index]) {
                ss_real ws[9], m[9];
                int e;
                for (e = 0; e < 9; ++e) ws[e] = SS_AT(R + RO + k, e);
                ss_matrix_multiply_transposed(ws, robot->platform_from_sensor[index], m);
                for (e = 0; e < 9; ++e) SS_AT(R + RO + k, e) = m[e];
            }
            if (++index == sensors) index = 0;
        }
        for (k = 0; k < 9; ++k) carry->world_from_prev[k] = R[k * RS + RO - 1 + count];

        /* ---- 2. relative rotations and their nearest U-joints (an item starting a frame gets a throwaway one) ---- */
        special = 0;
        SS_CHUNKS(c, k, lanes) {
            ss_real e[5], a[3], cs[4], m[9];
            int i;
            item_joint_entries(order, R + RO - 1 + k, R + RO + k, stride, e);
            special |= item_joint(e, a, cs, SS_ATAN2_KERNEL3);
            for (i = 0; i < 3; ++i) ang[i][k] = a[i];
            item_joint_matrix(order, cs, m);
            for (i = 0; i < 9; ++i) J[i][k] = m[i];
        }
        if (special) {
            for (k = 0; k < count; ++k) {
                ss_real e[5], a[3], cs[4];
                int i;
                item_joint_entries(order, R + RO - 1 + k, R + RO + k, stride, e);
                (void)item_joint(e, a, cs, SS_ATAN2_3);
                for (i = 0; i < 3; ++i) ang[i][k] = a[i];
            }
        }
    } else {
        SS_INPUT_CHUNKS(c, src, 2, k) {
            const ss_real *v = src + 2 * (k - c);
            const ss_real x = v[0], y = v[1];
            ss_real cs[4], m[9];
            int i;
            special |= SS_SINCOS_DEG_SPECIAL(x) | SS_SINCOS_DEG_SPECIAL(y); /* NaN and inf among them */
            SS_SINCOS_DEG_KERNEL(x, &cs[1], &cs[0]);
            SS_SINCOS_DEG_KERNEL(y, &cs[3], &cs[2]);
            item_joint_matrix(order, cs, m);
            for (i = 0; i < 9; ++i) J[i][k] = m[i];
            ang[0][k] = x;
            ang[1][k] = y;
            ang[2][k] = SS_C(0.0);
        }
        if (special) {
            ss_status st;
            const size_t bad = ss_pipeline_first_bad(kind, in, count, &st);
            if (bad < count) return bad; /* nothing written yet */
            for (k = 0; k < count; ++k) { /* huge angles */
                ss_real cs[4], m[9];
                int i;
                SS_SINCOS_DEG(in[2 * k], &cs[1], &cs[0]);
                SS_SINCOS_DEG(in[2 * k + 1], &cs[3], &cs[2]);
                item_joint_matrix(order, cs, m);
                for (i = 0; i < 9; ++i) J[i][k] = m[i];
            }
        }
    }
#undef SS_INPUT_CHUNKS

    /* ---- 3. the kinematic chain (serial), the joint outputs, the bodies' positions and matrices ---- */
    frame = first_item / per_frame;
    index = first_item % per_frame;
    {
        ss_real lo[9], p[3];
        int e;
        for (e = 0; e < 9; ++e) lo[e] = carry->p0_from_body[e];
        for (e = 0; e < 3; ++e) p[e] = carry->xyz_mm[e];
        for (k = 0; k < count; ++k) {
            if (index == 0) { /* a frame starts: P0 at the origin */
                for (e = 0; e < 9; ++e) lo[e] = e % 4 == 0 ? SS_C(1.0) : SS_C(0.0);
                p[0] = p[1] = p[2] = SS_C(0.0);
            }
            if (joints_in || index > 0) { /* module j: Trans_z(d1) Rot(joint) Trans_z(d2) */
                const size_t j = joints_in ? index : index - 1, at = frame * n + j - carry->joint_base;
                const size_t body = frame * sensors + j - carry->body_base;
                const ss_real d1 = robot->d1_mm[j], d2 = robot->d2_mm[j];
                ss_real next[9];
                if (!joints_in || out->joint_deg != in - 2 * first_item) {
                    out->joint_deg[2 * at] = ang[0][k];
                    out->joint_deg[2 * at + 1] = ang[1][k];
                }
                if (out->twist_deg != NULL) out->twist_deg[at] = ang[2][k];
                if (order == SS_JOINT_ORDER_YX) item_chain_yx(lo, J, k, next);
                else item_chain_xy(lo, J, k, next);
                p[0] += d1 * lo[2] + d2 * next[2];
                p[1] += d1 * lo[5] + d2 * next[5];
                p[2] += d1 * lo[8] + d2 * next[8];
                for (e = 0; e < 9; ++e) lo[e] = next[e];
                if (bodies == 0) first_body = body;
                item_place(out, body, lo, p, E, bodies++);
                if (j + 1 == n) { /* G: the tool transform on top of Pn (Eq. 9) */
                    const ss_real *t = robot->tool_xyz_mm;
                    p[0] += lo[0] * t[0] + lo[1] * t[1] + lo[2] * t[2];
                    p[1] += lo[3] * t[0] + lo[4] * t[1] + lo[5] * t[2];
                    p[2] += lo[6] * t[0] + lo[7] * t[1] + lo[8] * t[2];
                    item_multiply(lo, robot->pn_from_g, next);
                    item_place(out, body + 1, next, p, E, bodies++);
                }
            }
            if (++index == per_frame) {
                index = 0;
                ++frame;
            }
        }
        for (e = 0; e < 9; ++e) carry->p0_from_body[e] = lo[e];
        for (e = 0; e < 3; ++e) carry->xyz_mm[e] = p[e];
    }

    /* ---- 4. Euler angles of the bodies placed in this block (they are consecutive in out) ---- */
    if (out->rpy_deg == NULL || bodies == 0) return count;
    {
        const size_t body_lanes = (bodies + SS_PIPELINE_LANES - 1) / SS_PIPELINE_LANES * SS_PIPELINE_LANES;
        ss_real *dst = out->rpy_deg + 3 * first_body;
        for (k = bodies; k < body_lanes; ++k) { /* padding: identity */
            E[0][k] = E[3][k] = E[6][k] = SS_C(1.0);
            E[1][k] = E[2][k] = E[4][k] = E[5][k] = SS_C(0.0);
        }
        special = 0;
        SS_CHUNKS(c, k, body_lanes) {
            ss_real a[3];
            special |= item_euler(E[0][k], E[1][k], E[2][k], E[3][k], E[4][k], E[5][k], E[6][k], a, SS_ATAN2_KERNEL3);
            rpy[0][k] = a[0];
            rpy[1][k] = a[1];
            rpy[2][k] = a[2];
        }
        if (special) {
            for (k = 0; k < bodies; ++k) {
                ss_real a[3];
                (void)item_euler(E[0][k], E[1][k], E[2][k], E[3][k], E[4][k], E[5][k], E[6][k], a, SS_ATAN2_3);
                rpy[0][k] = a[0];
                rpy[1][k] = a[1];
                rpy[2][k] = a[2];
            }
        }
        for (k = 0; k < bodies; ++k) {
            dst[3 * k] = rpy[0][k];
            dst[3 * k + 1] = rpy[1][k];
            dst[3 * k + 2] = rpy[2][k];
        }
    }
    return count;
}
