/* Helpers shared by the C test programs: a seeded generator, checked allocation and result buffers. */
#ifndef SS_TEST_BUFFERS_H
#define SS_TEST_BUFFERS_H

#include <stddef.h>
#include <stdint.h>

#include "snakesense/snakesense.h"

/* splitmix64: a seeded, portable generator for the randomised checks (one sequence per program). */
uint64_t next_u64(void);
double uniform(double lo, double hi); /* in [lo, hi) */

/* malloc that exits (status 2) when out of memory. */
void *xmalloc(size_t bytes);

/* Output buffers for T frames of an n-module robot, every field present. */
typedef struct {
    int n, frames;
    ss_real *joint, *twist, *xyz, *matrix, *rpy;
} outputs;

void outputs_alloc(outputs *o, int n, int frames);
void outputs_free(outputs *o);
void fill_nan(ss_real *p, size_t count);
/* Fill with NaN, so that anything left unwritten fails a comparison. */
void outputs_clear(outputs *o);
/* The ss_shape of frame `frame`. */
ss_shape shape_at(const outputs *o, int frame);

#endif
