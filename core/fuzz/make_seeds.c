/*
 * Seed corpus for fuzz_wt901 (core/fuzz/run.sh): a few streams of encoded WT901 packets,
 * with and without garbage, a corrupted checksum and a cut packet, and snakesense CAN frames.
 * Usage: make_seeds DIR. Each file is one fuzz input: split seed byte, then the stream.
 */
#include <stdio.h>
#include <string.h>

#include "snakesense/ss_can.h"
#include "snakesense/ss_wt901.h"

static int write_seed(const char *dir, int index, const unsigned char *data, size_t size) {
    char path[1024];
    FILE *f;
    snprintf(path, sizeof path, "%s/seed_%02d", dir, index);
    f = fopen(path, "wb");
    if (f == NULL || fwrite(data, 1, size, f) != size) {
        fprintf(stderr, "make_seeds: cannot write %s\n", path);
        return 1;
    }
    return fclose(f) != 0;
}

int main(int argc, char **argv) {
    static const unsigned char types[] = {0x50, 0x51, 0x52, 0x53, 0x54, 0x59, 0x55, 0x56};
    static unsigned char buf[4096];
    int seed, failed = 0;
    if (argc != 2) {
        fprintf(stderr, "usage: make_seeds DIR\n");
        return 2;
    }
    for (seed = 0; seed < 8; ++seed) {
        size_t size = 0;
        int k;
        buf[size++] = (unsigned char)(seed * 37);
        for (k = 0; k < 24; ++k) {
            int16_t w[4];
            int j;
            for (j = 0; j < 4; ++j) w[j] = (int16_t)((k * 7919 + j * 104729 + seed * 31) % 65536 - 32768);
            if (seed >= 2 && k % 5 == 2) w[1] = 0x5555;
            ss_wt901_encode(types[(k + seed) % (seed < 4 ? 6 : 8)], w, buf + size);
            if (seed >= 3 && k == 10) buf[size + 10] ^= 0x11; /* corrupted checksum */
            size += SS_WT901_PACKET_SIZE;
            if (seed >= 4 && k % 6 == 3) { /* garbage with a fake header */
                static const unsigned char junk[] = {0x00, 0x55, 0x53, 0xFF, 0x55, 0x12};
                memcpy(buf + size, junk, sizeof junk);
                size += sizeof junk;
            }
            if (seed >= 5 && k == 15) size -= 4; /* cut packet */
        }
        failed |= write_seed(argv[1], seed, buf, size);
    }
    { /* CAN frames laid out as the target reads them: id lo, id hi, id bit 23, DLC, 8 data, spare */
        size_t size = 0;
        int kind, node;
        buf[size++] = 0;
        for (kind = 0; kind < 4; ++kind) {
            for (node = 0; node < 64; node += 21) {
                ss_can_message m;
                ss_can_frame f;
                memset(&m, 0, sizeof m);
                m.kind = (ss_can_kind)kind;
                m.node = (uint8_t)node;
                m.raw[0] = -32768;
                m.raw[1] = 32767;
                m.raw[2] = (int16_t)(node * 100);
                m.counter = (uint8_t)node;
                if (ss_can_pack(&m, &f) != SS_OK) return 1;
                buf[size++] = (unsigned char)(f.id & 0xFF);
                buf[size++] = (unsigned char)(f.id >> 8);
                buf[size++] = 0;
                buf[size++] = (unsigned char)(f.dlc | (kind << 4));
                memcpy(buf + size, f.data, 8);
                size += 8;
                buf[size++] = 0;
            }
        }
        failed |= write_seed(argv[1], 8, buf, size);
    }
    return failed;
}
