/*
 * Private: the stages of one pipeline block (see ss_pipeline.h). ss_pipeline.c includes this
 * file once per compiled variant, with SS_BLOCK_NAME (the function's name), SS_BLOCK_TARGET
 * (its target attribute, or nothing) and SS_BLOCK_LANES (its vectors' width in items, a
 * divisor of SS_PIPELINE_LANES) defined.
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

/* Block arrays aligned to the widest vector's size (x86 variants; no use on a microcontroller's stack). */
#if SS_PIPELINE_X86
#define SS_ALIGNED __attribute__((aligned(64)))
#else
#define SS_ALIGNED
#endif

/* for (k = 0; k < lanes; ++k) in whole vectors, c the chunk: the inner loop's constant trip count
 * spares the vectoriser its remainder loops (code size, branches). */
#define SS_CHUNKS(c, k, lanes)                                                                   \
    for (size_t c = 0; c < (lanes); c += SS_BLOCK_LANES)                                      \
        for (k = c; k < c + SS_BLOCK_LANES; ++k)

/*
 * The kinematic chain's state, the pose of the last placed body, and its steps. Two versions
 * with the same arithmetic, operation for operation: rows of scalars (portable), and columns of
 * 4-lane vectors (GCC/Clang vector extensions, for the x86 variants): next = lo * J is then 15
 * vector operations instead of 39 scalar ones, and the chain is the one serial stage.
 *
 * A module's product skips J's structural zero (entry 3 for "yx", 1 for "xy"): the same sums as
 * ss_matrix_multiply but for the sign of an exact zero, which no output tells apart
 * (core/tests/test_pipeline.c compares with the per-step functions).
 */
typedef struct {
    ss_real lo[9], p[3];
} chain_s;

SS_ITEM void chain_s_load(chain_s *c, const ss_pipeline_carry *carry) {
    int e;
    for (e = 0; e < 9; ++e) c->lo[e] = carry->p0_from_body[e];
    for (e = 0; e < 3; ++e) c->p[e] = carry->xyz_mm[e];
}

SS_ITEM void chain_s_save(const chain_s *c, ss_pipeline_carry *carry) {
    int e;
    for (e = 0; e < 9; ++e) carry->p0_from_body[e] = c->lo[e];
    for (e = 0; e < 3; ++e) carry->xyz_mm[e] = c->p[e];
}

SS_ITEM void chain_s_reset(chain_s *c) { /* a frame starts: P0 at the origin */
    int e;
    for (e = 0; e < 9; ++e) c->lo[e] = e % 4 == 0 ? SS_C(1.0) : SS_C(0.0);
    c->p[0] = c->p[1] = c->p[2] = SS_C(0.0);
}

/* Module: Trans_z(d1) Rot(J(k)) Trans_z(d2). */
SS_ITEM void chain_s_module(chain_s *c, ss_joint_order order, ss_real J[9][SS_PIPELINE_BLOCK], size_t k, ss_real d1,
                            ss_real d2) {
    ss_real next[9];
    int i;
    for (i = 0; i < 3; ++i) {
        const ss_real a0 = c->lo[3 * i], a1 = c->lo[3 * i + 1], a2 = c->lo[3 * i + 2];
        if (order == SS_JOINT_ORDER_YX) {
            next[3 * i] = a0 * J[0][k] + a2 * J[6][k];
            next[3 * i + 1] = a0 * J[1][k] + a1 * J[4][k] + a2 * J[7][k];
        } else {
            next[3 * i] = a0 * J[0][k] + a1 * J[3][k] + a2 * J[6][k];
            next[3 * i + 1] = a1 * J[4][k] + a2 * J[7][k];
        }
        next[3 * i + 2] = a0 * J[2][k] + a1 * J[5][k] + a2 * J[8][k];
    }
    for (i = 0; i < 3; ++i) c->p[i] += d1 * c->lo[3 * i + 2] + d2 * next[3 * i + 2];
    for (i = 0; i < 9; ++i) c->lo[i] = next[i];
}

/* A placed body: position and matrix to out (where wanted), the entries its Euler angles need to E. */
SS_ITEM void place(const ss_shape *out, size_t body, const ss_real m[9], const ss_real p[3],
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

SS_ITEM void chain_s_place(const chain_s *c, const ss_shape *out, size_t body, ss_real E[7][2 * SS_PIPELINE_BLOCK],
                           size_t slot) {
    place(out, body, c->lo, c->p, E, slot);
}

/* G: the tool transform on top of Pn (Eq. 9), placed as body `body`; the chain ends its frame here. */
SS_ITEM void chain_s_tool(chain_s *c, const ss_robot *robot, const ss_shape *out, size_t body,
                          ss_real E[7][2 * SS_PIPELINE_BLOCK], size_t slot) {
    const ss_real *t = robot->tool_xyz_mm;
    ss_real g[9];
    int i;
    for (i = 0; i < 3; ++i) c->p[i] += c->lo[3 * i] * t[0] + c->lo[3 * i + 1] * t[1] + c->lo[3 * i + 2] * t[2];
    item_multiply(c->lo, robot->pn_from_g, g);
    place(out, body, g, c->p, E, slot);
}

#if SS_PIPELINE_X86
typedef double ss_v4 __attribute__((vector_size(32))); /* a column (row 0, 1, 2, unused) */
typedef struct {
    ss_v4 col[3], p;
} chain_v;

#define SS_CHAIN_V static inline __attribute__((always_inline, target("avx2")))

SS_CHAIN_V void chain_v_load(chain_v *c, const ss_pipeline_carry *carry) {
    const ss_real *m = carry->p0_from_body, *p = carry->xyz_mm;
    int j;
    for (j = 0; j < 3; ++j) c->col[j] = (ss_v4){m[j], m[3 + j], m[6 + j], 0.0};
    c->p = (ss_v4){p[0], p[1], p[2], 0.0};
}

SS_CHAIN_V void chain_v_save(const chain_v *c, ss_pipeline_carry *carry) {
    int i, j;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) carry->p0_from_body[3 * i + j] = c->col[j][i];
        carry->xyz_mm[i] = c->p[i];
    }
}

SS_CHAIN_V void chain_v_reset(chain_v *c) {
    c->col[0] = (ss_v4){1.0, 0.0, 0.0, 0.0};
    c->col[1] = (ss_v4){0.0, 1.0, 0.0, 0.0};
    c->col[2] = (ss_v4){0.0, 0.0, 1.0, 0.0};
    c->p = (ss_v4){0.0, 0.0, 0.0, 0.0};
}

SS_CHAIN_V ss_v4 chain_v_splat(ss_real x) { return (ss_v4){x, x, x, x}; }

/* As chain_s_module: column j of lo * J is col0 J0j + col1 J1j + col2 J2j, summed in that order. */
SS_CHAIN_V void chain_v_module(chain_v *c, ss_joint_order order, ss_real J[9][SS_PIPELINE_BLOCK], size_t k,
                               ss_real d1, ss_real d2) {
    const ss_v4 c0 = c->col[0], c1 = c->col[1], c2 = c->col[2];
    ss_v4 n0, n1;
    const ss_v4 n2 = c0 * chain_v_splat(J[2][k]) + c1 * chain_v_splat(J[5][k]) + c2 * chain_v_splat(J[8][k]);
    if (order == SS_JOINT_ORDER_YX) {
        n0 = c0 * chain_v_splat(J[0][k]) + c2 * chain_v_splat(J[6][k]);
        n1 = c0 * chain_v_splat(J[1][k]) + c1 * chain_v_splat(J[4][k]) + c2 * chain_v_splat(J[7][k]);
    } else {
        n0 = c0 * chain_v_splat(J[0][k]) + c1 * chain_v_splat(J[3][k]) + c2 * chain_v_splat(J[6][k]);
        n1 = c1 * chain_v_splat(J[4][k]) + c2 * chain_v_splat(J[7][k]);
    }
    c->p = c->p + (chain_v_splat(d1) * c2 + chain_v_splat(d2) * n2);
    c->col[0] = n0;
    c->col[1] = n1;
    c->col[2] = n2;
}

SS_CHAIN_V void chain_v_place_columns(const ss_v4 col[3], ss_v4 p, const ss_shape *out, size_t body,
                                      ss_real E[7][2 * SS_PIPELINE_BLOCK], size_t slot) {
    ss_real m[9], q[3];
    int i, j;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) m[3 * i + j] = col[j][i];
        q[i] = p[i];
    }
    place(out, body, m, q, E, slot);
}

SS_CHAIN_V void chain_v_place(const chain_v *c, const ss_shape *out, size_t body, ss_real E[7][2 * SS_PIPELINE_BLOCK],
                              size_t slot) {
    chain_v_place_columns(c->col, c->p, out, body, E, slot);
}

SS_CHAIN_V void chain_v_tool(chain_v *c, const ss_robot *robot, const ss_shape *out, size_t body,
                             ss_real E[7][2 * SS_PIPELINE_BLOCK], size_t slot) {
    const ss_real *t = robot->tool_xyz_mm, *g = robot->pn_from_g;
    const ss_v4 c0 = c->col[0], c1 = c->col[1], c2 = c->col[2];
    ss_v4 gc[3];
    int j;
    c->p = c->p + (c0 * chain_v_splat(t[0]) + c1 * chain_v_splat(t[1]) + c2 * chain_v_splat(t[2]));
    for (j = 0; j < 3; ++j) gc[j] = c0 * chain_v_splat(g[j]) + c1 * chain_v_splat(g[3 + j]) + c2 * chain_v_splat(g[6 + j]);
    chain_v_place_columns(gc, c->p, out, body, E, slot);
}
#endif

#endif /* SS_PIPELINE_ITEMS_DEFINED */

/* The chain's version: vector columns where the variant says so (SS_BLOCK_VECTOR_CHAIN), else rows. */
#undef SS_CHAIN
#if SS_PIPELINE_X86 && defined(SS_BLOCK_VECTOR_CHAIN)
#define SS_CHAIN(step) SS_CHAIN_(chain_v_, step)
#else
#define SS_CHAIN(step) SS_CHAIN_(chain_s_, step)
#endif
#define SS_CHAIN_(prefix, step) SS_CHAIN__(prefix, step)
#define SS_CHAIN__(prefix, step) prefix##step
#define chain_s_state chain_s
#define chain_v_state chain_v

SS_BLOCK_TARGET size_t SS_BLOCK_NAME(SS_PIPELINE_VARIANT_ARGS) {
    /* R's items start one vector in (RO), so that stage 1's stores are aligned; the item before the
     * block sits just before them. */
    enum { K = SS_PIPELINE_BLOCK, RO = SS_BLOCK_LANES, RS = SS_PIPELINE_BLOCK + SS_BLOCK_LANES };
    const size_t n = (size_t)robot->modules, sensors = n + 1;
    const int joints_in = kind == SS_PIPELINE_JOINTS;
    const size_t per_frame = joints_in ? n : sensors;
    const ss_joint_order order = robot->joint_order;
    /* The vector loops run over whole vectors (chunks of SS_BLOCK_LANES items), reading the
     * input in place but for the last, partial chunk: that comes from `tail`, padded with
     * harmless items (zero angles, identity rotations). */
    const size_t lanes = (count + SS_BLOCK_LANES - 1) / SS_BLOCK_LANES * SS_BLOCK_LANES;
    const size_t whole = count / SS_BLOCK_LANES * SS_BLOCK_LANES;
    const size_t width = joints_in ? 2 : kind == SS_PIPELINE_EULER ? 3 : kind == SS_PIPELINE_QUATERNION ? 4 : 9;
    const size_t stride = RS;
    ss_real tail[9 * SS_BLOCK_LANES];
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
        for (k = count - whole; k < SS_BLOCK_LANES; ++k)
            for (e = 0; e < width; ++e) tail[width * k + e] = pad[kind][e];
    }
/* for each chunk c of the input, src its first item's w values (a constant), k over its items;
 * the input of item k is src + w * (k - c). */
#define SS_INPUT_CHUNKS(c, src, w, k)                                                               \
    for (size_t c = 0; c < lanes; c += SS_BLOCK_LANES)                                         \
        for (const ss_real *src = c < whole ? in + (w) * c : tail; src != NULL; src = NULL)        \
            for (k = c; k < c + SS_BLOCK_LANES; ++k)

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
        SS_CHAIN(state) ch;
        SS_CHAIN(load)(&ch, carry);
        for (k = 0; k < count; ++k) {
            if (index == 0) SS_CHAIN(reset)(&ch);
            if (joints_in || index > 0) { /* module j */
                const size_t j = joints_in ? index : index - 1, at = frame * n + j - carry->joint_base;
                const size_t body = frame * sensors + j - carry->body_base;
                if (!joints_in || out->joint_deg != in - 2 * first_item) {
                    out->joint_deg[2 * at] = ang[0][k];
                    out->joint_deg[2 * at + 1] = ang[1][k];
                }
                if (out->twist_deg != NULL) out->twist_deg[at] = ang[2][k];
                SS_CHAIN(module)(&ch, order, J, k, robot->d1_mm[j], robot->d2_mm[j]);
                if (bodies == 0) first_body = body;
                SS_CHAIN(place)(&ch, out, body, E, bodies++);
                if (j + 1 == n) SS_CHAIN(tool)(&ch, robot, out, body + 1, E, bodies++);
            }
            if (++index == per_frame) {
                index = 0;
                ++frame;
            }
        }
        SS_CHAIN(save)(&ch, carry);
    }

    /* ---- 4. Euler angles of the bodies placed in this block (they are consecutive in out) ---- */
    if (out->rpy_deg == NULL || bodies == 0) return count;
    {
        const size_t body_lanes = (bodies + SS_BLOCK_LANES - 1) / SS_BLOCK_LANES * SS_BLOCK_LANES;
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
