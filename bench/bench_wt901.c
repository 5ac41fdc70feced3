/*
 * WT901 parse throughput of the C core: ss_wt901_parse over a byte stream in memory.
 * Built and run by bench/bench_sensors.py with the package's compiler flags.
 *
 *   bench_wt901 STREAM_FILE REPEATS [CHUNK_BYTES]
 *
 * Reads STREAM_FILE into memory, then parses it REPEATS times with a fresh parser, feeding
 * CHUNK_BYTES at a time (default: the whole stream in one call sequence). Prints, one per
 * line: "mb_per_s X" for each repeat (1 MB = 1e6 bytes), then "packets N", "bytes_skipped N",
 * "checksum_errors N" and "word_sum N" (a sum over every decoded word, so the work cannot be
 * optimised away and the result can be compared with Python's).
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "snakesense/ss_wt901.h"

static double now_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int main(int argc, char **argv) {
    FILE *f;
    unsigned char *data;
    long size;
    int repeats, r;
    size_t chunk;
    ss_wt901_parser parser;
    long long word_sum = 0;
    if (argc < 3) {
        fprintf(stderr, "usage: bench_wt901 STREAM_FILE REPEATS [CHUNK_BYTES]\n");
        return 2;
    }
    f = fopen(argv[1], "rb");
    if (f == NULL) {
        fprintf(stderr, "bench_wt901: cannot open %s\n", argv[1]);
        return 2;
    }
    fseek(f, 0, SEEK_END);
    size = ftell(f);
    fseek(f, 0, SEEK_SET);
    data = (unsigned char *)malloc((size_t)size + 1);
    if (data == NULL || fread(data, 1, (size_t)size, f) != (size_t)size) {
        fprintf(stderr, "bench_wt901: cannot read %s\n", argv[1]);
        return 2;
    }
    fclose(f);
    repeats = atoi(argv[2]);
    chunk = argc > 3 ? (size_t)atol(argv[3]) : (size_t)size;
    if (chunk == 0) chunk = (size_t)size;
    for (r = 0; r < repeats; ++r) {
        size_t pos = 0;
        long long sum = 0;
        double t0, t1;
        ss_wt901_parser_initialise(&parser);
        t0 = now_s();
        while (pos < (size_t)size) {
            const size_t end = pos + chunk < (size_t)size ? pos + chunk : (size_t)size;
            while (pos < end) {
                ss_wt901_packet p;
                int complete;
                pos += ss_wt901_parse(&parser, data + pos, end - pos, &p, &complete);
                if (complete) sum += p.word[0] + p.word[1] + p.word[2] + p.word[3];
            }
        }
        t1 = now_s();
        word_sum = sum;
        printf("mb_per_s %.3f\n", (double)size / 1e6 / (t1 - t0));
    }
    printf("packets %lu\nbytes_skipped %lu\nchecksum_errors %lu\nword_sum %lld\n", (unsigned long)parser.packets,
           (unsigned long)parser.bytes_skipped, (unsigned long)parser.checksum_errors, word_sum);
    free(data);
    return 0;
}
