#include "buffers.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

static uint64_t g_rng = 0x5eed5eed5eedULL;

uint64_t next_u64(void) {
    uint64_t z = (g_rng += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

double uniform(double lo, double hi) { return lo + (hi - lo) * ((double)(next_u64() >> 11) * 0x1.0p-53); }

void *xmalloc(size_t bytes) {
    void *p = malloc(bytes ? bytes : 1);
    if (p == NULL) {
        fprintf(stderr, "out of memory\n");
        exit(2);
    }
    return p;
}

void outputs_alloc(outputs *o, int n, int frames) {
    const size_t t = (size_t)frames, b = (size_t)n + 1;
    o->n = n;
    o->frames = frames;
    o->joint = (ss_real *)xmalloc(sizeof(ss_real) * t * (size_t)n * 2);
    o->twist = (ss_real *)xmalloc(sizeof(ss_real) * t * (size_t)n);
    o->xyz = (ss_real *)xmalloc(sizeof(ss_real) * t * b * 3);
    o->matrix = (ss_real *)xmalloc(sizeof(ss_real) * t * b * 9);
    o->rpy = (ss_real *)xmalloc(sizeof(ss_real) * t * b * 3);
}

void fill_nan(ss_real *p, size_t count) {
    size_t k;
    for (k = 0; k < count; ++k) p[k] = (ss_real)NAN;
}

void outputs_clear(outputs *o) {
    const size_t t = (size_t)o->frames, n = (size_t)o->n, b = n + 1;
    fill_nan(o->joint, t * n * 2);
    fill_nan(o->twist, t * n);
    fill_nan(o->xyz, t * b * 3);
    fill_nan(o->matrix, t * b * 9);
    fill_nan(o->rpy, t * b * 3);
}

void outputs_free(outputs *o) {
    free(o->joint);
    free(o->twist);
    free(o->xyz);
    free(o->matrix);
    free(o->rpy);
}

ss_shape shape_at(const outputs *o, int frame) {
    const size_t f = (size_t)frame, n = (size_t)o->n, b = n + 1;
    ss_shape s;
    s.joint_deg = o->joint + f * n * 2;
    s.twist_deg = o->twist + f * n;
    s.xyz_mm = o->xyz + f * b * 3;
    s.matrix = o->matrix + f * b * 9;
    s.rpy_deg = o->rpy + f * b * 3;
    return s;
}
