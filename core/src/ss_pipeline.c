/* The shape pipeline over blocks, its compiled variants and the run-time choice among them (ss_pipeline.h). */

/* No fused multiply-adds anywhere in this file (the kernels inlined from headers included): every
 * variant rounds alike. GCC in ISO C mode does not contract; Clang does unless told, and its
 * AVX-512 target includes FMA. core/CMakeLists.txt also passes -ffp-contract=off. */
#if defined(__clang__)
#pragma clang fp contract(off)
#endif
#include "ss_pipeline.h"

#include "ss_math.h"

#include <stdint.h>

/* Portable: SSE2 on x86-64 and NEON on AArch64 hold 2 doubles; the float build pads nothing. */
#define SS_BLOCK_NAME ss_pipeline_block_portable
#define SS_BLOCK_TARGET
#define SS_BLOCK_LANES (SS_PIPELINE_LANES < 2 ? SS_PIPELINE_LANES : 2)
#include "ss_pipeline_impl.h"
#undef SS_BLOCK_NAME
#undef SS_BLOCK_TARGET
#undef SS_BLOCK_LANES

#if SS_PIPELINE_X86
#define SS_BLOCK_VECTOR_CHAIN
#define SS_BLOCK_NAME ss_pipeline_block_avx2
#define SS_BLOCK_TARGET __attribute__((target("avx2")))
#define SS_BLOCK_LANES 4
#include "ss_pipeline_impl.h"
#undef SS_BLOCK_NAME
#undef SS_BLOCK_TARGET
#undef SS_BLOCK_LANES

#define SS_BLOCK_NAME ss_pipeline_block_avx512
#if defined(__clang__)
#define SS_BLOCK_TARGET __attribute__((target("avx512f,avx512dq,avx512vl,avx512bw"), min_vector_width(512)))
#else
#define SS_BLOCK_TARGET __attribute__((target("avx512f,avx512dq,avx512vl,avx512bw,prefer-vector-width=512")))
#endif
#define SS_BLOCK_LANES 8
#include "ss_pipeline_impl.h"
#undef SS_BLOCK_NAME
#undef SS_BLOCK_TARGET
#undef SS_BLOCK_LANES

#include <immintrin.h>

/* dst = src with non-temporal stores (no read of dst's lines first, nothing left in the cache):
 * a large batch's outputs are written once and not read back soon, and on a memory-bound
 * machine the read-for-ownership of every output line is half the traffic. */
__attribute__((target("avx2"))) static void stream_avx2(ss_real *dst, const ss_real *src, size_t count) {
    for (; count > 0 && ((uintptr_t)dst & 31u) != 0; --count) *dst++ = *src++;
    for (; count >= 4; count -= 4, dst += 4, src += 4) _mm256_stream_pd(dst, _mm256_loadu_pd(src));
    for (; count > 0; --count) *dst++ = *src++;
}

__attribute__((target("avx512f"))) static void stream_avx512(ss_real *dst, const ss_real *src, size_t count) {
    for (; count > 0 && ((uintptr_t)dst & 63u) != 0; --count) *dst++ = *src++;
    for (; count >= 8; count -= 8, dst += 8, src += 8) _mm512_stream_pd(dst, _mm512_loadu_pd(src));
    for (; count > 0; --count) *dst++ = *src++;
}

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

typedef size_t (*block_fn)(SS_PIPELINE_VARIANT_ARGS);

static block_fn variant_block(ss_pipeline_variant variant) {
    if (variant == SS_PIPELINE_AUTO) variant = ss_pipeline_best_variant();
    if (!ss_pipeline_variant_available(variant)) return NULL;
#if SS_PIPELINE_X86
    if (variant == SS_PIPELINE_AVX2) return ss_pipeline_block_avx2;
    if (variant == SS_PIPELINE_AVX512) return ss_pipeline_block_avx512;
#endif
    return ss_pipeline_block_portable;
}

#if SS_PIPELINE_X86
/* Bodies and joints written by items [0, item) of a call: where item's block starts writing. */
static void outputs_before(ss_pipeline_input kind, size_t n, size_t item, size_t *body, size_t *joint) {
    if (kind == SS_PIPELINE_JOINTS) {
        const size_t frame = item / n, j = item % n;
        *body = frame * (n + 1) + j;
        *joint = item;
    } else {
        const size_t frame = item / (n + 1), s = item % (n + 1), j = s == 0 ? 0 : s - 1;
        *body = frame * (n + 1) + j;
        *joint = frame * n + j;
    }
}
#endif

/* Batches whose outputs exceed this many bytes go out through non-temporal stores (x86 variants). */
#ifndef SS_PIPELINE_STREAM_BYTES
#define SS_PIPELINE_STREAM_BYTES (4u << 20)
#endif

typedef void (*stream_fn)(ss_real *dst, const ss_real *src, size_t count);

ss_status ss_pipeline_run(const ss_robot *robot, ss_pipeline_input kind, size_t frames, const ss_real *in,
                          const ss_shape *out, size_t *failed_frame, ss_pipeline_variant variant) {
    static const ss_real identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    const block_fn block = variant_block(variant);
    ss_pipeline_carry carry;
    size_t n, per_frame, width, items, first, k;
    stream_fn stream = NULL;
#if SS_PIPELINE_X86
    /* Staging for streamed outputs: one block's joints (<= K) and bodies (<= 2K). */
    ss_real st_joint[2 * SS_PIPELINE_BLOCK], st_twist[SS_PIPELINE_BLOCK], st_xyz[6 * SS_PIPELINE_BLOCK];
    ss_real st_matrix[18 * SS_PIPELINE_BLOCK], st_rpy[6 * SS_PIPELINE_BLOCK];
    ss_shape stage;
#endif
    if (failed_frame != NULL) *failed_frame = 0;
    if (block == NULL || robot == NULL || out == NULL || out->joint_deg == NULL || in == NULL ||
        robot->modules < 1 || robot->modules > SS_MAX_MODULES || input_width(kind) == 0)
        return SS_ERROR_ARGUMENT;
    n = (size_t)robot->modules;
    per_frame = n + (kind == SS_PIPELINE_JOINTS ? 0 : 1);
    width = input_width(kind);
    items = frames * per_frame;
#if SS_PIPELINE_X86
    if (block == ss_pipeline_block_avx512) stream = stream_avx512;
    if (block == ss_pipeline_block_avx2) stream = stream_avx2;
    if (frames * (3 * n + 15 * (n + 1)) * sizeof(ss_real) < SS_PIPELINE_STREAM_BYTES) stream = NULL;
    stage.joint_deg = st_joint;
    stage.twist_deg = out->twist_deg != NULL ? st_twist : NULL;
    stage.xyz_mm = out->xyz_mm != NULL ? st_xyz : NULL;
    stage.matrix = out->matrix != NULL ? st_matrix : NULL;
    stage.rpy_deg = out->rpy_deg != NULL ? st_rpy : NULL;
#endif
    for (k = 0; k < 9; ++k) carry.world_from_prev[k] = carry.p0_from_body[k] = identity[k];
    carry.xyz_mm[0] = carry.xyz_mm[1] = carry.xyz_mm[2] = SS_C(0.0);
    carry.body_base = carry.joint_base = 0;
    for (first = 0; first < items;) {
        const size_t span = items - first < SS_PIPELINE_BLOCK ? items - first : SS_PIPELINE_BLOCK;
        const ss_real *block_in = in + first * width;
        size_t count = span, done;
        for (;;) {
            if (stream == NULL) {
                done = block(robot, kind, first, count, block_in, out, &carry);
            } else {
#if SS_PIPELINE_X86 /* into the staging arrays, then out in one streamed copy per output */
                size_t b0, j0, b1, j1;
                outputs_before(kind, n, first, &b0, &j0);
                outputs_before(kind, n, first + count, &b1, &j1);
                carry.body_base = b0;
                carry.joint_base = j0;
                done = block(robot, kind, first, count, block_in, &stage, &carry);
                if (done == count) {
                    stream(out->joint_deg + 2 * j0, st_joint, 2 * (j1 - j0));
                    if (out->twist_deg != NULL) stream(out->twist_deg + j0, st_twist, j1 - j0);
                    if (out->xyz_mm != NULL) stream(out->xyz_mm + 3 * b0, st_xyz, 3 * (b1 - b0));
                    if (out->matrix != NULL) stream(out->matrix + 9 * b0, st_matrix, 9 * (b1 - b0));
                    if (out->rpy_deg != NULL) stream(out->rpy_deg + 3 * b0, st_rpy, 3 * (b1 - b0));
                }
#endif
            }
            if (done == count) break;
            { /* bad input: finish the frames before the bad one (they are good), then report it */
                ss_status st;
                const size_t bad_frame = (first + ss_pipeline_first_bad(kind, block_in, span, &st)) / per_frame;
                const size_t good = bad_frame * per_frame > first ? bad_frame * per_frame - first : 0;
                if (good < count && good > 0) {
                    count = good;
                    continue;
                }
#if SS_PIPELINE_X86
                if (stream != NULL) _mm_sfence();
#endif
                if (failed_frame != NULL) *failed_frame = bad_frame;
                return st;
            }
        }
        first += count;
    }
#if SS_PIPELINE_X86
    if (stream != NULL) _mm_sfence(); /* the streamed stores are seen before the caller's next ones */
#endif
    if (failed_frame != NULL) *failed_frame = frames;
    return SS_OK;
}
