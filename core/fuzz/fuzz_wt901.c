/*
 * libFuzzer target for the WT901 parser and the CAN codecs (core/fuzz/run.sh builds and runs it).
 *
 * Input byte 0 seeds the split schedule; the rest is a WT901 byte stream, parsed once in a
 * single call and again in pseudo-random pieces (1..32 bytes, and empty calls). Checked:
 *  - both parses give the same packets and the same counters;
 *  - every byte is accounted for: 11 x packets + bytes_skipped + held == bytes fed, held <= 10;
 *  - each packet is the 11 bytes of the stream that end where it completed, re-encoded
 *    exactly by ss_wt901_encode, and data[] is its payload;
 *  - packets / unknown_types counters match what was returned.
 * The same bytes, cut into 13-byte records (id 2 bytes, extra id byte, DLC, 8 data bytes,
 * spare), feed ss_can_unpack / ss_can_unpack_witmotion / ss_can_pack / ss_wt901_command: accepted
 * frames repack to the same bytes, rejections have the documented status, and outputs are
 * untouched on error.
 * Any violation aborts (libFuzzer reports it as a crash); ASan and UBSan watch every access.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "snakesense/ss_can.h"
#include "snakesense/ss_wt901.h"

#define MAX_INPUT 16384
#define MAX_PACKETS (MAX_INPUT / SS_WT901_PACKET_SIZE + 1)

typedef struct {
    ss_wt901_packet packet[MAX_PACKETS];
    size_t end[MAX_PACKETS]; /* stream offset just past each packet */
    size_t count;
    ss_wt901_parser parser;
} run;

static run g_whole, g_split;

#define REQUIRE(condition) \
    do {                   \
        if (!(condition)) abort(); \
    } while (0)

static uint32_t next(uint32_t *state) { /* xorshift32 */
    uint32_t x = *state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    return *state = x;
}

/* Feed data[from, to) until it is all consumed, recording each packet and where it ended. */
static void feed(run *r, const uint8_t *data, size_t from, size_t to) {
    size_t used = from;
    do {
        int complete = -1;
        ss_wt901_packet p;
        const size_t n = ss_wt901_parse(&r->parser, data + used, to - used, &p, &complete);
        REQUIRE(n <= to - used);
        REQUIRE(complete == 0 || complete == 1);
        REQUIRE(n > 0 || complete == 0);
        REQUIRE(r->parser.length < SS_WT901_PACKET_SIZE);
        used += n;
        if (complete) {
            REQUIRE(r->count < MAX_PACKETS);
            r->packet[r->count] = p;
            r->end[r->count] = used;
            ++r->count;
        } else {
            REQUIRE(used == to); /* no packet: everything was taken */
        }
    } while (used < to);
}

static void check_stream(const uint8_t *stream, size_t size, uint8_t seed) {
    size_t i, pos = 0;
    uint32_t state = 0x9E3779B9u ^ ((uint32_t)seed << 8) ^ (uint32_t)size;
    if (state == 0) state = 1;
    ss_wt901_parser_initialise(&g_whole.parser);
    g_whole.count = 0;
    feed(&g_whole, stream, 0, size);

    ss_wt901_parser_initialise(&g_split.parser);
    g_split.count = 0;
    while (pos < size) {
        size_t n = next(&state) % 33; /* 0..32: empty calls too */
        if (n > size - pos) n = size - pos;
        feed(&g_split, stream, pos, pos + n);
        pos += n;
    }

    REQUIRE(g_whole.count == g_split.count);
    REQUIRE(g_whole.parser.packets == g_split.parser.packets);
    REQUIRE(g_whole.parser.bytes_skipped == g_split.parser.bytes_skipped);
    REQUIRE(g_whole.parser.checksum_errors == g_split.parser.checksum_errors);
    REQUIRE(g_whole.parser.unknown_types == g_split.parser.unknown_types);
    REQUIRE(g_whole.parser.length == g_split.parser.length);
    REQUIRE(memcmp(g_whole.parser.buffer, g_split.parser.buffer, g_whole.parser.length) == 0);
    REQUIRE(g_whole.parser.packets == g_whole.count);
    REQUIRE(11u * g_whole.count + g_whole.parser.bytes_skipped + g_whole.parser.length == size);
    REQUIRE(g_whole.parser.length == 0 || g_whole.parser.buffer[0] == SS_WT901_HEADER);
    REQUIRE(memcmp(g_whole.parser.buffer, stream + size - g_whole.parser.length, g_whole.parser.length) == 0);
    {
        uint32_t unknown = 0;
        for (i = 0; i < g_whole.count; ++i) {
            const ss_wt901_packet *p = &g_whole.packet[i], *q = &g_split.packet[i];
            uint8_t again[SS_WT901_PACKET_SIZE];
            REQUIRE(g_whole.end[i] == g_split.end[i]);
            REQUIRE(g_whole.end[i] >= SS_WT901_PACKET_SIZE && (i == 0 || g_whole.end[i] >= g_whole.end[i - 1] + 11));
            REQUIRE(p->type == q->type && memcmp(p->word, q->word, sizeof p->word) == 0 &&
                    memcmp(p->data, q->data, sizeof p->data) == 0);
            ss_wt901_encode(p->type, p->word, again);
            REQUIRE(memcmp(again, stream + g_whole.end[i] - 11, 11) == 0);
            REQUIRE(memcmp(p->data, again + 2, 8) == 0);
            switch (p->type) {
            case SS_WT901_TIME: case SS_WT901_ACCEL: case SS_WT901_GYRO:
            case SS_WT901_ANGLE: case SS_WT901_MAG: case SS_WT901_QUATERNION: break;
            default: ++unknown;
            }
        }
        REQUIRE(unknown == g_whole.parser.unknown_types);
    }
}

static void check_can(const uint8_t *data, size_t size) {
    size_t at;
    for (at = 0; at + 13 <= size; at += 13) {
        const uint8_t *r = data + at;
        ss_can_frame f, again;
        ss_can_message m, keep;
        uint8_t type = 0xEE;
        int16_t w[3] = {1, 2, 3};
        ss_status st;
        /* ids mostly near ours (0x000..0x3FF), sometimes anything */
        f.id = (r[2] & 0x80u) ? ((uint32_t)r[0] | (uint32_t)r[1] << 8 | (uint32_t)r[2] << 16 | (uint32_t)r[12] << 24)
                              : (((uint32_t)r[0] | (uint32_t)r[1] << 8) & 0x3FFu);
        f.dlc = (uint8_t)(r[3] & 0x0Fu);
        memcpy(f.data, r + 4, 8);
        memset(&m, 0xA5, sizeof m);
        keep = m;
        st = ss_can_unpack(&f, &m);
        if (f.id < 0x100u || f.id > 0x1FFu) {
            REQUIRE(st == SS_ERROR_ARGUMENT && memcmp(&m, &keep, sizeof m) == 0);
        } else if (f.dlc != 8) {
            REQUIRE(st == SS_ERROR_RANGE && memcmp(&m, &keep, sizeof m) == 0);
        } else {
            REQUIRE(st == SS_OK);
            REQUIRE((uint32_t)m.kind == (f.id - 0x100u) / 64u && m.node == (f.id & 0x3Fu));
            REQUIRE(ss_can_pack(&m, &again) == SS_OK);
            REQUIRE(again.id == f.id && again.dlc == 8 && memcmp(again.data, f.data, 8) == 0);
        }
        st = ss_can_unpack_witmotion(&f, &type, w);
        if (f.dlc == 8 && f.data[0] == 0x55 && f.data[1] >= 0x51 && f.data[1] <= 0x54) {
            REQUIRE(st == SS_OK && type == f.data[1]);
            REQUIRE((uint16_t)w[0] == (uint16_t)(f.data[2] | f.data[3] << 8));
            REQUIRE((uint16_t)w[2] == (uint16_t)(f.data[6] | f.data[7] << 8));
        } else {
            REQUIRE(st == SS_ERROR_ARGUMENT && type == 0xEE && w[0] == 1 && w[1] == 2 && w[2] == 3);
        }
        { /* command frames */
            uint8_t cmd[5];
            const uint16_t value = (uint16_t)(r[1] | r[2] << 8);
            ss_wt901_command(r[0], value, cmd);
            REQUIRE(cmd[0] == 0xFF && cmd[1] == 0xAA && cmd[2] == r[0] && cmd[3] == r[1] && cmd[4] == r[2]);
        }
        /* pack arbitrary messages */
        memset(&m, 0, sizeof m);
        m.kind = (ss_can_kind)(r[3] >> 4 & 0x7u);
        m.node = r[4];
        memcpy(m.raw, r + 5, sizeof m.raw);
        m.counter = r[11];
        m.status = r[12];
        memset(&again, 0x3C, sizeof again);
        st = ss_can_pack(&m, &again);
        if (m.node >= 64 || (unsigned)m.kind > 3u) {
            REQUIRE(st == SS_ERROR_ARGUMENT && again.id == 0x3C3C3C3Cu);
        } else {
            ss_can_message back;
            REQUIRE(st == SS_OK && again.dlc == 8);
            REQUIRE(ss_can_unpack(&again, &back) == SS_OK && back.kind == m.kind && back.node == m.node);
        }
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    if (size < 1 || size > MAX_INPUT) return 0;
    check_stream(data + 1, size - 1, data[0]);
    check_can(data, size);
    return 0;
}
