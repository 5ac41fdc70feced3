/* Private: libm calls and constants at the configured precision. */
#ifndef SS_MATH_H
#define SS_MATH_H

#include <math.h>

#include "snakesense/ss_types.h"

#ifdef SS_USE_FLOAT
#define SS_SIN sinf
#define SS_COS cosf
#define SS_ATAN2 atan2f
#define SS_SQRT sqrtf
#define SS_FABS fabsf
#define SS_C(x) x##f
#else
#define SS_SIN sin
#define SS_COS cos
#define SS_ATAN2 ss_atan2
#define SS_SQRT sqrt
#define SS_FABS fabs
#define SS_C(x) x
#endif

#define SS_DEG_FROM_RAD SS_C(57.295779513082320876798154814105)
#define SS_RAD_FROM_DEG SS_C(0.017453292519943295769236907684886)

/* True when x is neither NaN nor infinite (x - x is 0 only for finite x). */
#define SS_FINITE(x) (((x) - (x)) == SS_C(0.0))

#ifndef SS_USE_FLOAT
/*
 * atan2 for the per-frame path. The pipeline calls atan2 about 6 times per module per
 * frame and glibc's correctly-rounded atan2 was 40% of its instructions. This follows
 * Cephes' atan (S. L. Moshier): reduce to t in [0, tan(pi/8)], then
 * atan(t) = t + t z P(z)/Q(z), z = t^2, a (4,5) rational approximation with peak
 * relative error 1.8e-16. Tested against libm in core/tests (max error < 1e-15 rad).
 */
static const double ATAN_P[5] = {-8.750608600031904122785e-1, -1.615753718733365076637e1,
                                 -7.500855792314704667340e1, -1.228866684490136173410e2,
                                 -6.485021904942025371773e1};
static const double ATAN_Q[5] = {2.485846490142306297962e1, 1.650270098316988542046e2,
                                 4.328810604912902668951e2, 4.853903996359136964868e2,
                                 1.945506571482613964425e2};
#define SS_PI 3.14159265358979323846
#define SS_PI_2 1.57079632679489661923
#define SS_PI_4 0.78539816339744830962
#define SS_TAN_PI_8 0.41421356237309504880
#define SS_PI_2_LO 6.123233995736765886130e-17 /* pi/2 - SS_PI_2 */

static inline double ss_atan2(double y, double x) {
    /* Selects rather than branches where the compiler can: on random input, mispredicted
     * branches cost a third of a frame (measured; smooth sensor data predicts well). */
    const double ax = fabs(x), ay = fabs(y);
    const int swap = ay > ax;
    const double mn = swap ? ax : ay, mx = swap ? ay : ax; /* atan(mn / mx) in [0, pi/4] */
    const int reduce = mn > SS_TAN_PI_8 * mx;              /* atan(u) = pi/4 + atan((u - 1) / (u + 1)) */
    const double t = (reduce ? mn - mx : mn) / (reduce ? mn + mx : mx);
    const double z = t * t;
    double r;
    /* Zeros, infinities and NaN: rare, leave them to libm. */
    if (!(mx > 0.0) || !SS_FINITE(mx)) return atan2(y, x);
    r = z * ((((ATAN_P[0] * z + ATAN_P[1]) * z + ATAN_P[2]) * z + ATAN_P[3]) * z + ATAN_P[4]) /
        (((((z + ATAN_Q[0]) * z + ATAN_Q[1]) * z + ATAN_Q[2]) * z + ATAN_Q[3]) * z + ATAN_Q[4]);
    r = (reduce ? SS_PI_4 : 0.0) + (t * r + t + (reduce ? 0.5 * SS_PI_2_LO : 0.0));
    r = swap ? (SS_PI_2 - r) + SS_PI_2_LO : r;
    r = x < 0.0 ? (SS_PI - r) + 2.0 * SS_PI_2_LO : r;
    return copysign(r, y);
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

static inline void ss_sincos_deg(double deg, double *s, double *c) {
    double r, x, z, sr, cr;
    long k;
    if (!(fabs(deg) < 1e9)) { /* huge, infinite or NaN: leave it to libm */
        *s = sin(deg * SS_RAD_FROM_DEG);
        *c = cos(deg * SS_RAD_FROM_DEG);
        return;
    }
    k = (long)(deg * (1.0 / 90.0) + copysign(0.5, deg)); /* nearest quadrant */
    r = deg - 90.0 * (double)k;                                /* exact, |r| <= 45 (+ rounding) */
    x = r * SS_RAD_FROM_DEG;
    z = x * x;
    sr = x + x * z * (((((SIN_C[0] * z + SIN_C[1]) * z + SIN_C[2]) * z + SIN_C[3]) * z + SIN_C[4]) * z + SIN_C[5]);
    cr = 1.0 - 0.5 * z +
         z * z * (((((COS_C[0] * z + COS_C[1]) * z + COS_C[2]) * z + COS_C[3]) * z + COS_C[4]) * z + COS_C[5]);
    { /* quadrant k mod 4 (also for negative k, two's complement) */
        const int odd = (int)(k & 1);
        const double sign_s = 1.0 - (double)(k & 2), sign_c = 1.0 - (double)((k + 1) & 2);
        *s = sign_s * (odd ? cr : sr);
        *c = sign_c * (odd ? sr : cr);
    }
}
#define SS_SINCOS_DEG ss_sincos_deg
#else
#define SS_SINCOS_DEG(d, s, c) (*(s) = sinf((d) * SS_RAD_FROM_DEG), *(c) = cosf((d) * SS_RAD_FROM_DEG))
#endif

#endif /* SS_MATH_H */
