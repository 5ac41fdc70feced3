/* Private: libm calls and constants at the configured precision. */
#ifndef SS_MATH_H
#define SS_MATH_H

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "snakesense/ss_types.h"

#ifdef SS_USE_FLOAT
#define SS_SIN sinf
#define SS_COS cosf
#define SS_ATAN2 ss_atan2f
#define SS_SQRT sqrtf
#define SS_FABS fabsf
#define SS_COPYSIGN copysignf
#define SS_C(x) x##f
#else
#define SS_SIN sin
#define SS_COS cos
#define SS_ATAN2 ss_atan2
#define SS_SQRT sqrt
#define SS_FABS fabs
#define SS_COPYSIGN copysign
#define SS_C(x) x
#endif

#define SS_DEG_FROM_RAD SS_C(57.295779513082320876798154814105)
#define SS_RAD_FROM_DEG SS_C(0.017453292519943295769236907684886)

/* The kernels are inlined into every pipeline variant's loops, where a call would stop the vectoriser. */
#if defined(__GNUC__) || defined(__clang__)
#define SS_KERNEL static inline __attribute__((always_inline))
#else
#define SS_KERNEL static inline
#endif

/* True when x is neither NaN nor infinite (x - x is 0 only for finite x). */
#define SS_FINITE(x) (((x) - (x)) == SS_C(0.0))

#ifndef SS_USE_FLOAT
/*
 * atan2 for the per-frame path. The pipeline calls atan2 6 times per module per frame and
 * glibc's correctly-rounded atan2 was 40% of its instructions. The reduction follows Cephes'
 * atan (S. L. Moshier): |y|, |x| to t = min/max in [0, 1], then t > tan(pi/8) to
 * (t - 1) / (t + 1), i.e. t in [0, tan(pi/8)]. There atan(t) = t + t z P(z), z = t^2, with
 * P the degree-9 minimax polynomial of core/tools/remez_atan.py: relative error 3.5e-17 in
 * exact arithmetic (a third of an ulp), so the total is the evaluation's rounding. Unlike
 * Cephes' rational P/Q it needs no second division (the slowest vector instruction here).
 * Tested against libm in core/tests (max error < 1e-15 rad).
 */
/* atan(t) = t + t z P(z), P = sum ATAN_C[i] z^i, degree 9: relative error 3.52e-17 */
static const double ATAN_C[10] = {-0.3333333333333015,   0.19999999999088958,  -0.14285714195261642,
                                  0.11111106653604415,   -0.09090782412911357, 0.0769006830702361,
                                  -0.0664112124590038,   0.0569253925233442,   -0.04359095922016927,
                                  0.02125985147308456};
#define SS_PI 3.14159265358979323846
#define SS_PI_2 1.57079632679489661923
#define SS_PI_4 0.78539816339744830962
#define SS_TAN_PI_8 0.41421356237309504880
#define SS_PI_2_LO 6.123233995736765886130e-17 /* pi/2 - SS_PI_2 */

/* Flags of the kernels' special cases: 64 bits, as wide as a double (no packing in vector code). */
typedef int64_t ss_flag;

/* atan2(y, x) reduced to atan(num / den) with den > 0 (for the kernels below). */
typedef struct {
    double num, den, y;
    int swap, reduce, negative;
} ss_atan2_parts;

/* Selects rather than branches: on random input, mispredicted branches cost a third of a frame
 * (measured; smooth sensor data predicts well). Each select picks a value, never an expression
 * (x - 0 and 0 - (-x) are x exactly), so that a compiler that may not evaluate floating-point
 * operations speculatively (-ftrapping-math) still turns them into blends: the loops over
 * arrays of arguments vectorise (core/src/ss_pipeline_impl.h). */
SS_KERNEL ss_atan2_parts ss_atan2_reduce(double y, double x) {
    ss_atan2_parts p;
    const double ax = fabs(x), ay = fabs(y);
    const int swap = ay > ax;
    const double mn = swap ? ax : ay, mx = swap ? ay : ax; /* atan(mn / mx) in [0, pi/4] */
    const int reduce = mn > SS_TAN_PI_8 * mx;              /* atan(u) = pi/4 + atan((u - 1) / (u + 1)) */
    p.num = mn - (reduce ? mx : 0.0);
    p.den = (reduce ? mn : 0.0) + mx;
    p.y = y;
    p.swap = swap;
    p.reduce = reduce;
    p.negative = x < 0.0;
    return p;
}

/* atan2 from its reduction and t = num / den in [-tan(pi/8), tan(pi/8)]. */
SS_KERNEL double ss_atan2_finish(ss_atan2_parts p, double t) {
    const double z = t * t;
    double r;
    { /* P(z) by Estrin's scheme: a third of Horner's dependency chain, for the vector loops */
        const double z2 = z * z, z4 = z2 * z2;
        const double p01 = ATAN_C[0] + ATAN_C[1] * z, p23 = ATAN_C[2] + ATAN_C[3] * z;
        const double p45 = ATAN_C[4] + ATAN_C[5] * z, p67 = ATAN_C[6] + ATAN_C[7] * z;
        const double p89 = ATAN_C[8] + ATAN_C[9] * z;
        const double p03 = p01 + p23 * z2, p47 = p45 + p67 * z2;
        r = z * (p03 + (p47 + p89 * z4) * z4);
    }
    r = (p.reduce ? SS_PI_4 : 0.0) + (t * r + t + (p.reduce ? 0.5 * SS_PI_2_LO : 0.0));
    r = ((p.swap ? SS_PI_2 : 0.0) - (p.swap ? r : -r)) + (p.swap ? SS_PI_2_LO : 0.0);                 /* pi/2 - r */
    r = ((p.negative ? SS_PI : 0.0) - (p.negative ? r : -r)) + (p.negative ? 2.0 * SS_PI_2_LO : 0.0); /* pi - r */
    return copysign(r, p.y);
}

/* The kernel for finite (y, x) with max(|x|, |y|) > 0; ss_atan2 adds the special cases. */
SS_KERNEL double ss_atan2_kernel(double y, double x) {
    const ss_atan2_parts p = ss_atan2_reduce(y, x);
    return ss_atan2_finish(p, p.num / p.den);
}

/* Non-zero where ss_atan2_kernel does not apply: both arguments zero, or one infinite or NaN. */
SS_KERNEL ss_flag ss_atan2_special(double y, double x) {
    const double sum = fabs(x) + fabs(y); /* 0 for two zeros, NaN or inf for NaN or inf (or huge: libm then) */
    return (ss_flag)(!(sum > 0.0) | !(sum <= DBL_MAX));
}

static inline double ss_atan2(double y, double x) {
    /* Zeros, infinities and NaN: rare, leave them to libm. */
    if (ss_atan2_special(y, x)) return atan2(y, x);
    return ss_atan2_kernel(y, x);
}

/*
 * Three atan2 at once, with one division: t_i = num_i / den_i is num_i * (den_j den_k) / (den_0
 * den_1 den_2). The divider is the pipeline's bottleneck (an AVX-512 division costs as much per
 * lane as an AVX2 one), and each item needs three angles. The shared reciprocal adds at most a
 * few ulp to t, i.e. below 2e-16 rad to the angle (core/tests measures the total against libm).
 * Non-zero when a kernel does not apply or the product of the denominators leaves the normal
 * range (arguments below about 1e-100); then ss_atan2_3 computes the three one by one.
 */
SS_KERNEL ss_flag ss_atan2_kernel3(const double y[3], const double x[3], double r[3]) {
    const ss_atan2_parts p0 = ss_atan2_reduce(y[0], x[0]), p1 = ss_atan2_reduce(y[1], x[1]);
    const ss_atan2_parts p2 = ss_atan2_reduce(y[2], x[2]);
    const double d01 = p0.den * p1.den, product = d01 * p2.den, inv = 1.0 / product;
    r[0] = ss_atan2_finish(p0, p0.num * ((p1.den * p2.den) * inv));
    r[1] = ss_atan2_finish(p1, p1.num * ((p0.den * p2.den) * inv));
    r[2] = ss_atan2_finish(p2, p2.num * (d01 * inv));
    return ss_atan2_special(y[0], x[0]) | ss_atan2_special(y[1], x[1]) | ss_atan2_special(y[2], x[2]) |
           (ss_flag)(!(product >= DBL_MIN) | !(product <= DBL_MAX));
}

/* atan2 of three pairs: the kernel, or where it does not apply, ss_atan2 one by one. Returns 0. */
static inline ss_flag ss_atan2_3(const double y[3], const double x[3], double r[3]) {
    if (ss_atan2_kernel3(y, x, r)) {
        r[0] = ss_atan2(y[0], x[0]);
        r[1] = ss_atan2(y[1], x[1]);
        r[2] = ss_atan2(y[2], x[2]);
    }
    return 0;
}

/*
 * sin and cos of an angle in degrees, for the per-frame path (libm's sincos was a third of
 * its instructions). The reduction is exact in degrees: deg = 90 k + r with |r| <= 45 for |deg| < 1e9, so
 * multiples of 90 give exact zeros and ones. Then Cephes' sin/cos minimax polynomials on
 * [-pi/4, pi/4] (S. L. Moshier). Tested against libm in core/tests (max error < 1e-15).
 */
static const double SIN_C[6] = {1.58962301576546568060e-10, -2.50507477628578072866e-8,
                                2.75573136213857245213e-6,  -1.98412698295895385996e-4,
                                8.33333333332211858878e-3,  -1.66666666666666307295e-1};
static const double COS_C[6] = {-1.13585365213876817300e-11, 2.08757008419747316778e-9,
                                -2.75573141792967388112e-7,  2.48015872888517045348e-5,
                                -1.38888888888730564116e-3,  4.16666666666665929218e-2};

/* The kernel for |deg| < 1e9 (larger angles give garbage, never undefined behaviour), branch-free
 * so that loops vectorise; ss_sincos_deg adds the rest. */
SS_KERNEL void ss_sincos_deg_kernel(double deg, double *s, double *c) {
    /* The quadrant k = trunc(deg / 90 + copysign(0.5, deg)), the rounding of the first version
     * of this kernel (so that results are those of before, bit for bit), in doubles only: the
     * last mantissa bits of k + 1.5 * 2^52 hold k in two's complement (k mod 4 included). No
     * conversion to an integer type, whose overflow would be undefined for the huge angles this
     * kernel is not meant for (the caller redoes those), and whose 32-bit lanes would halve
     * AVX-512's. trunc is one instruction with SSE4.1 and later (the AVX2 and AVX-512 variants). */
    const double big = 0x1.8p52, k = trunc(deg * (1.0 / 90.0) + copysign(0.5, deg));
    const double shifted = k + big;
    const double r = deg - 90.0 * k; /* exact, |r| <= 45 (+ rounding) */
    const double x = r * SS_RAD_FROM_DEG, z = x * x;
    const double sr =
        x + x * z * (((((SIN_C[0] * z + SIN_C[1]) * z + SIN_C[2]) * z + SIN_C[3]) * z + SIN_C[4]) * z + SIN_C[5]);
    const double cr = 1.0 - 0.5 * z +
        z * z * (((((COS_C[0] * z + COS_C[1]) * z + COS_C[2]) * z + COS_C[3]) * z + COS_C[4]) * z + COS_C[5]);
    uint64_t q;
    memcpy(&q, &shifted, sizeof q);
    { /* quadrant k mod 4; selects of values (see ss_atan2_kernel), on 64-bit conditions (full vector lanes) */
        const double vs = (q & 1u) != 0 ? cr : sr, vc = (q & 1u) != 0 ? sr : cr;
        *s = (q & 2u) != 0 ? -vs : vs;
        *c = ((q + 1u) & 2u) != 0 ? -vc : vc;
    }
}

/* 1 where ss_sincos_deg_kernel does not apply: huge, infinite or NaN. */
SS_KERNEL ss_flag ss_sincos_deg_special(double deg) { return (ss_flag)!(fabs(deg) < 1e9); }

static inline void ss_sincos_deg(double deg, double *s, double *c) {
    if (ss_sincos_deg_special(deg)) { /* leave it to libm */
        *s = sin(deg * SS_RAD_FROM_DEG);
        *c = cos(deg * SS_RAD_FROM_DEG);
        return;
    }
    ss_sincos_deg_kernel(deg, s, c);
}
#define SS_SINCOS_DEG ss_sincos_deg
#define SS_SINCOS_DEG_KERNEL ss_sincos_deg_kernel
#define SS_SINCOS_DEG_SPECIAL ss_sincos_deg_special
#define SS_ATAN2_KERNEL3 ss_atan2_kernel3
#define SS_ATAN2_3 ss_atan2_3
#else
/* Float (microcontroller) build: libm throughout; no special cases to patch up afterwards. */
typedef int ss_flag;
static inline void ss_sincos_deg(float deg, float *s, float *c) {
    *s = sinf(deg * SS_RAD_FROM_DEG);
    *c = cosf(deg * SS_RAD_FROM_DEG);
}
static inline float ss_atan2f(float y, float x) { return atan2f(y, x); } /* a function to point at */
static inline ss_flag ss_atan2f_3(const float y[3], const float x[3], float r[3]) {
    r[0] = atan2f(y[0], x[0]);
    r[1] = atan2f(y[1], x[1]);
    r[2] = atan2f(y[2], x[2]);
    return 0;
}
#define SS_SINCOS_DEG ss_sincos_deg
#define SS_SINCOS_DEG_KERNEL ss_sincos_deg
#define SS_SINCOS_DEG_SPECIAL(d) (!SS_FINITE(d)) /* libm takes any finite angle; the pipeline's input check */
#define SS_ATAN2_KERNEL3 ss_atan2f_3
#define SS_ATAN2_3 ss_atan2f_3
#endif

#endif /* SS_MATH_H */
