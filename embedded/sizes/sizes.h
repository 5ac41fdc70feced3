/*
 * The feature images: each links one feature of the core into an otherwise empty program, so
 * that the linker map shows what that feature costs in flash and static RAM (embedded/report.py
 * sums the map's input sections by library). Run under QEMU, each also prints the caller-owned
 * state it needs and the stack its calls used:
 *     feature NAME state BYTES io BYTES stack BYTES status CODE
 * `state` is what must live as long as the feature is used (ss_robot, a parser), `io` the
 * per-call buffers at n = SIZES_MODULES, `stack` the deepest stack of the calls (painted probe).
 */
#ifndef SS_SIZES_H
#define SS_SIZES_H

#include "snakesense/snakesense.h"
#include "target.h"

#define SIZES_MODULES 20

static void sizes_report(const char *name, size_t state, size_t io, size_t stack, int status) {
    ss_target_print("feature ");
    ss_target_print(name);
    ss_target_print(" state ");
    ss_target_print_uint(state);
    ss_target_print(" io ");
    ss_target_print_uint(io);
    ss_target_print(" stack ");
    ss_target_print_uint(stack);
    ss_target_print(" status ");
    ss_target_print_uint((unsigned long)status);
    ss_target_print("\n");
}

#endif
