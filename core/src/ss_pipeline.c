/* The shape pipeline over blocks, its compiled variants and the run-time choice among them (ss_pipeline.h). */
#include "ss_pipeline.h"

#include "ss_math.h"

#define SS_BLOCK_NAME ss_pipeline_block_portable
#define SS_BLOCK_TARGET
#include "ss_pipeline_impl.h"
#undef SS_BLOCK_NAME
#undef SS_BLOCK_TARGET

#if SS_PIPELINE_X86
#define SS_BLOCK_NAME ss_pipeline_block_avx2
#define SS_BLOCK_TARGET __attribute__((target("avx2")))
#include "ss_pipeline_impl.h"
#undef SS_BLOCK_NAME
#undef SS_BLOCK_TARGET

#define SS_BLOCK_NAME ss_pipeline_block_avx512
#if defined(__clang__)
#define SS_BLOCK_TARGET __attribute__((target("avx512f,avx512dq,avx512vl,avx512bw"), min_vector_width(512)))
#else
#define SS_BLOCK_TARGET __attribute__((target("avx512f,avx512dq,avx512vl,avx512bw,prefer-vector-width=512")))
#endif
#include "ss_pipeline_impl.h"
#undef SS_BLOCK_NAME
#undef SS_BLOCK_TARGET

static int cpu_avx2(void) { return __builtin_cpu_supports("avx2"); }

static int cpu_avx512(void) {
    return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
           __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512bw");
}
#endif

int ss_pipeline_variant_available(ss_pipeline_variant variant) {
    switch (variant) {
    case SS_PIPELINE_AUTO:
    case SS_PIPELINE_PORTABLE: return 1;
#if SS_PIPELINE_X86
    case SS_PIPELINE_AVX2: return cpu_avx2();
    case SS_PIPELINE_AVX512: return cpu_avx512();
#else
    case SS_PIPELINE_AVX2:
    case SS_PIPELINE_AVX512: return 0;
#endif
    }
    return 0;
}

ss_pipeline_variant ss_pipeline_best_variant(void) {
    if (ss_pipeline_variant_available(SS_PIPELINE_AVX512)) return SS_PIPELINE_AVX512;
    if (ss_pipeline_variant_available(SS_PIPELINE_AVX2)) return SS_PIPELINE_AVX2;
    return SS_PIPELINE_PORTABLE;
}

static size_t input_width(ss_pipeline_input kind) {
    switch (kind) {
    case SS_PIPELINE_EULER: return 3;
    case SS_PIPELINE_QUATERNION: return 4;
    case SS_PIPELINE_MATRIX: return 9;
    case SS_PIPELINE_JOINTS: return 2;
    }
    return 0;
}

/* Status of one item's reading, as the per-item conversions of ss_rotation.c report it. */
static ss_status item_status(ss_pipeline_input kind, const ss_real *v) {
    size_t k;
    if (kind == SS_PIPELINE_QUATERNION) {
        const ss_real n2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3];
        const ss_real lo = SS_C(1.0) - (ss_real)SS_QUATERNION_NORM_TOLERANCE;
        const ss_real hi = SS_C(1.0) + (ss_real)SS_QUATERNION_NORM_TOLERANCE;
        if (!SS_FINITE(n2)) return SS_ERROR_NOT_FINITE;
        return n2 < lo * lo || n2 > hi * hi ? SS_ERROR_NOT_UNIT : SS_OK;
    }
    for (k = 0; k < input_width(kind); ++k) {
        if (!SS_FINITE(v[k])) return SS_ERROR_NOT_FINITE;
    }
    return SS_OK;
}

size_t ss_pipeline_first_bad(ss_pipeline_input kind, const ss_real *in, size_t count, ss_status *status) {
    const size_t width = input_width(kind), values = width * count;
    size_t k;
    int bad = 0;
    /* One pass without branches over the whole block (vectorised); the item is looked for only if needed. */
    if (kind == SS_PIPELINE_QUATERNION) {
        const ss_real lo = SS_C(1.0) - (ss_real)SS_QUATERNION_NORM_TOLERANCE;
        const ss_real hi = SS_C(1.0) + (ss_real)SS_QUATERNION_NORM_TOLERANCE;
        for (k = 0; k < count; ++k) {
            const ss_real *v = in + 4 * k;
            const ss_real n2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3];
            bad |= !(n2 >= lo * lo && n2 <= hi * hi); /* NaN fails too */
        }
    } else {
        for (k = 0; k < values; ++k) bad |= !SS_FINITE(in[k]);
    }
    *status = SS_OK;
    if (!bad) return count;
    for (k = 0; k < count; ++k) {
        *status = item_status(kind, in + width * k);
        if (*status != SS_OK) return k;
    }
    return count;
}

typedef void (*block_fn)(SS_PIPELINE_VARIANT_ARGS);

static block_fn variant_block(ss_pipeline_variant variant) {
    if (variant == SS_PIPELINE_AUTO) variant = ss_pipeline_best_variant();
    if (!ss_pipeline_variant_available(variant)) return NULL;
#if SS_PIPELINE_X86
    if (variant == SS_PIPELINE_AVX2) return ss_pipeline_block_avx2;
    if (variant == SS_PIPELINE_AVX512) return ss_pipeline_block_avx512;
#endif
    return ss_pipeline_block_portable;
}

ss_status ss_pipeline_run(const ss_robot *robot, ss_pipeline_input kind, size_t frames, const ss_real *in,
                          const ss_shape *out, size_t *failed_frame, ss_pipeline_variant variant) {
    static const ss_real identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    const block_fn block = variant_block(variant);
    ss_pipeline_carry carry;
    size_t per_frame, width, items, first, k;
    if (failed_frame != NULL) *failed_frame = 0;
    if (block == NULL || robot == NULL || out == NULL || out->joint_deg == NULL || in == NULL ||
        robot->modules < 1 || robot->modules > SS_MAX_MODULES || input_width(kind) == 0)
        return SS_ERROR_ARGUMENT;
    per_frame = (size_t)robot->modules + (kind == SS_PIPELINE_JOINTS ? 0 : 1);
    width = input_width(kind);
    items = frames * per_frame;
    for (k = 0; k < 9; ++k) carry.world_from_prev[k] = carry.p0_from_body[k] = identity[k];
    carry.xyz_mm[0] = carry.xyz_mm[1] = carry.xyz_mm[2] = SS_C(0.0);
    for (first = 0; first < items;) {
        const size_t count = items - first < SS_PIPELINE_BLOCK ? items - first : SS_PIPELINE_BLOCK;
        const ss_real *block_in = in + first * width;
        ss_status st;
        const size_t bad = ss_pipeline_first_bad(kind, block_in, count, &st);
        if (bad < count) { /* finish the frames before the bad one, then report it */
            const size_t bad_frame = (first + bad) / per_frame, done = bad_frame * per_frame;
            if (done > first) block(robot, kind, first, done - first, block_in, out, &carry);
            if (failed_frame != NULL) *failed_frame = bad_frame;
            return st;
        }
        block(robot, kind, first, count, block_in, out, &carry);
        first += count;
    }
    if (failed_frame != NULL) *failed_frame = frames;
    return SS_OK;
}
