/**
 * @file ss_types.h
 * @brief Scalar type, status codes and limits shared by every snakesense core module.
 *
 * The core is C99, allocates nothing and does no I/O. Every function works on
 * caller-owned memory. Conventions (frames, Euler order, units) are in
 * docs/conventions.md; this header only fixes the scalar type.
 *
 * Compile with -DSS_USE_FLOAT for single precision (MCUs with a float FPU);
 * the default is double.
 */
#ifndef SS_TYPES_H
#define SS_TYPES_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#ifdef SS_USE_FLOAT
typedef float ss_real;
#else
typedef double ss_real;
#endif

/** Largest number of modules a robot may have (sensors = modules + 1). Override at compile time. */
#ifndef SS_MAX_MODULES
#define SS_MAX_MODULES 64
#endif

/** Result of every core call that can fail. */
typedef enum {
    SS_OK = 0,
    SS_ERROR_ARGUMENT = 1,   /**< null pointer, count out of range, unknown enum value */
    SS_ERROR_NOT_FINITE = 2, /**< an input value is NaN or infinite */
    SS_ERROR_NOT_UNIT = 3,   /**< a quaternion's norm is outside 1 +- SS_QUATERNION_NORM_TOLERANCE */
    SS_ERROR_RANGE = 4       /**< a length is negative or a value is outside its physical range */
} ss_status;

/** Short English description of a status code (static string, never NULL). */
const char *ss_status_string(ss_status status);

#ifdef __cplusplus
}
#endif

#endif /* SS_TYPES_H */
