/*
 * Private: the shape pipeline over blocks of sensors (or joints), for one frame or many.
 *
 * Every public entry point of ss_shape.h that takes sensor readings or joint angles ends up
 * in ss_pipeline_run. It walks the frames' items (the n+1 sensors of each frame, or the n
 * joints for ss_forward) in blocks of up to SS_PIPELINE_BLOCK, in stages that each loop over
 * the whole block: sensor matrices (sincos), relative rotations and nearest U-joints (sqrt,
 * atan2), the kinematic chain (the only serial stage), Euler angles of the bodies (atan2).
 * Each stage but the chain is one loop without branches over independent items, which the
 * compiler vectorises: within a frame across its sensors, in a batch also across frames.
 * The arithmetic is that of ss_rotation.c and ss_joint.c operation for operation, so the
 * results are those of composing the public per-step functions (core/tests check it).
 *
 * ss_pipeline_impl.h holds the stages; ss_pipeline.c compiles them once portably (always,
 * and always tested) and, on x86-64 with GCC or Clang, again for AVX2 and for AVX-512,
 * chosen at run time from the CPU (SS_NO_SIMD_DISPATCH turns that off). No variant fuses
 * multiply-adds, so all of them give bit-identical results.
 */
#ifndef SS_PIPELINE_H
#define SS_PIPELINE_H

#include "snakesense/ss_shape.h"

/* x86-64 with GCC or Clang: AVX2 and AVX-512 variants too, picked with the CPU's cpuid bits. */
#if !defined(SS_USE_FLOAT) && !defined(SS_NO_SIMD_DISPATCH) && defined(__x86_64__) && \
    (defined(__GNUC__) || defined(__clang__))
#define SS_PIPELINE_X86 1
#else
#define SS_PIPELINE_X86 0
#endif

/* Items (sensors or joints) per block: bounds the stack, about 60 ss_real per item. Measured with
 * -fstack-usage and by make embedded (stack painting on the Cortex-M4F): float (blocks of 4)
 * 1.1 KB there, where the code before the pipeline took 0.4 KB; x86 (blocks of 32) 12 KB plus
 * 9 KB of staging in ss_pipeline_run. Double elsewhere (AArch64, or software double on a
 * microcontroller) takes blocks of 8: the portable variant gains little from longer ones. */
#ifndef SS_PIPELINE_BLOCK
#if SS_PIPELINE_X86
#define SS_PIPELINE_BLOCK 32
#elif defined(SS_USE_FLOAT)
#define SS_PIPELINE_BLOCK 4
#else
#define SS_PIPELINE_BLOCK 8
#endif
#endif

/* The vector loops run over multiples of this many items: the widest vector of the variants
 * compiled (AVX-512: 8 doubles; 2 for the portable variant's SSE2 or NEON); the float build is
 * for microcontrollers without vector units: no padding there. */
#ifndef SS_PIPELINE_LANES
#if SS_PIPELINE_X86
#define SS_PIPELINE_LANES 8
#elif defined(SS_USE_FLOAT)
#define SS_PIPELINE_LANES 1
#else
#define SS_PIPELINE_LANES 2
#endif
#endif
#if SS_PIPELINE_BLOCK % SS_PIPELINE_LANES != 0
#error "SS_PIPELINE_BLOCK must be a multiple of SS_PIPELINE_LANES"
#endif

typedef enum {
    SS_PIPELINE_EULER = 0,      /* [frames][n+1][3] WT901 roll, pitch, yaw, degrees */
    SS_PIPELINE_QUATERNION = 1, /* [frames][n+1][4] w, x, y, z */
    SS_PIPELINE_MATRIX = 2,     /* [frames][n+1][9] world_from_sensor, row-major */
    SS_PIPELINE_JOINTS = 3      /* [frames][n][2] theta_x, theta_y, degrees (forward kinematics) */
} ss_pipeline_input;

/* Which compiled variant runs the stages. */
typedef enum {
    SS_PIPELINE_AUTO = 0,     /* the best one this CPU runs */
    SS_PIPELINE_PORTABLE = 1, /* plain C99, no ISA assumptions (SSE2 on x86-64) */
    SS_PIPELINE_AVX2 = 2,
    SS_PIPELINE_AVX512 = 3
} ss_pipeline_variant;

/*
 * Run `frames` frames of input `kind` through the pipeline into `out` (layout of ss_shape;
 * pointers advance per frame). Stops at the first frame with bad input: *failed_frame (if
 * not NULL) receives its index, or `frames` when all succeed; earlier frames are complete.
 * Returns SS_ERROR_ARGUMENT if the variant is not compiled in or the CPU lacks it.
 */
ss_status ss_pipeline_run(const ss_robot *robot, ss_pipeline_input kind, size_t frames, const ss_real *in,
                          const ss_shape *out, size_t *failed_frame, ss_pipeline_variant variant);

/* The variant SS_PIPELINE_AUTO picks on this CPU. */
ss_pipeline_variant ss_pipeline_best_variant(void);

/* 1 if `variant` is compiled in and this CPU runs it. */
int ss_pipeline_variant_available(ss_pipeline_variant variant);

/* What a variant's stages need (shared by the variants, defined in ss_pipeline.c). */
typedef struct {
    ss_real p0_from_body[9];    /* the chain: orientation of the last placed body */
    ss_real xyz_mm[3];          /* and its origin */
    ss_real world_from_prev[9]; /* the sensor matrix of the item before the block */
    size_t body_base, joint_base; /* out's pointers address this body and joint (0: the call's first) */
} ss_pipeline_carry;

/* Checks one block's input; the index of its first bad item or `count`, and that item's status. */
size_t ss_pipeline_first_bad(ss_pipeline_input kind, const ss_real *in, size_t count, ss_status *status);

#define SS_PIPELINE_VARIANT_ARGS                                                                               \
    const ss_robot *robot, ss_pipeline_input kind, size_t first_item, size_t count, const ss_real *in,          \
        const ss_shape *out, ss_pipeline_carry *carry

/*
 * One block: items first_item .. first_item + count - 1 of the call (item = frame * per_frame +
 * index). Returns count, or the index (< count) of the first item with bad input, in which case
 * it has written nothing (neither out nor carry).
 */
size_t ss_pipeline_block_portable(SS_PIPELINE_VARIANT_ARGS);
#if SS_PIPELINE_X86
size_t ss_pipeline_block_avx2(SS_PIPELINE_VARIANT_ARGS);
size_t ss_pipeline_block_avx512(SS_PIPELINE_VARIANT_ARGS);
#endif

#endif /* SS_PIPELINE_H */
