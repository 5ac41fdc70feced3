/*
 * Tests of the WT901 and CAN codecs (ss_wt901.h, ss_can.h), built twice like test_core:
 * double (test_sensors) and float (SS_USE_FLOAT, test_sensors_float). No framework: every
 * check counts as passed or failed, failures print what was expected and what came out,
 * the last line is "N passed, N failed" and the exit code is non-zero on any failure.
 *
 * Expected bytes are built here by hand (header, little-endian words, checksum = low byte
 * of the sum), never with ss_wt901_encode, except where the encoder itself is under test.
 * testdata/wt901/ (written by testdata/wt901/generate.py, numpy only) is read at the end.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "snakesense/ss_can.h"
#include "snakesense/ss_wt901.h"

#include "check.h"


#ifndef SS_TESTDATA_DIR
#error "SS_TESTDATA_DIR must name the testdata/ folder"
#endif

/* ------------------------------------------------------------------ bookkeeping */


/* splitmix64: seeded and portable. */
static uint64_t g_rng = 0x5e45e45e45ULL;

static uint64_t next_u64(void) {
    uint64_t z = (g_rng += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

static unsigned below(unsigned n) { return (unsigned)(next_u64() % n); }

static void *xmalloc(size_t bytes) {
    void *p = malloc(bytes ? bytes : 1);
    if (p == NULL) {
        fprintf(stderr, "out of memory\n");
        exit(2);
    }
    return p;
}

/* ------------------------------------------------------------------ hand-built packets */

typedef struct {
    uint8_t type;
    int16_t word[4];
} packet_spec;

static uint8_t sum10(const uint8_t *b) {
    unsigned s = 0;
    int k;
    for (k = 0; k < 10; ++k) s += b[k];
    return (uint8_t)(s % 256u);
}

/* 55 TYPE w0L w0H ... w3L w3H SUM, independently of ss_wt901_encode. */
static void build_packet(const packet_spec *p, uint8_t out[11]) {
    int k;
    out[0] = 0x55;
    out[1] = p->type;
    for (k = 0; k < 4; ++k) {
        const long v = p->word[k] < 0 ? 65536L + p->word[k] : p->word[k];
        out[2 + 2 * k] = (uint8_t)(v % 256);
        out[3 + 2 * k] = (uint8_t)(v / 256);
    }
    out[10] = sum10(out);
}

static int is_valid_window(const uint8_t *b) { return b[0] == 0x55 && sum10(b) == b[10]; }

/* A random packet: known types mostly, payload bytes often 0x55 to tempt the parser. */
static packet_spec random_packet(void) {
    static const uint8_t types[6] = {0x50, 0x51, 0x52, 0x53, 0x54, 0x59};
    packet_spec p;
    int k;
    p.type = types[below(6)];
    for (k = 0; k < 4; ++k) {
        unsigned lo = below(256), hi = below(256);
        long v;
        if (below(6) == 0) lo = 0x55;
        if (below(6) == 0) hi = 0x55;
        v = (long)(lo + 256u * hi);
        p.word[k] = (int16_t)(v >= 32768 ? v - 65536 : v);
    }
    return p;
}

/* ------------------------------------------------------------------ parsing helpers */

typedef struct {
    ss_wt901_packet *packets;
    size_t count, capacity;
    ss_wt901_parser parser;
} parse_result;

static void result_init(parse_result *r, size_t capacity) {
    r->packets = (ss_wt901_packet *)xmalloc(capacity * sizeof *r->packets);
    r->count = 0;
    r->capacity = capacity;
    ss_wt901_parser_initialise(&r->parser);
}

static void result_free(parse_result *r) { free(r->packets); }

/* Feed one chunk completely, collecting packets; returns 0 if the parser misbehaved. */
static int feed(parse_result *r, const uint8_t *data, size_t size) {
    size_t used = 0;
    while (used < size) {
        ss_wt901_packet p;
        int complete = -1;
        const size_t n = ss_wt901_parse(&r->parser, data + used, size - used, &p, &complete);
        if (n > size - used || (n == 0 && !complete) || (complete != 0 && complete != 1)) return 0;
        used += n;
        if (complete) {
            if (r->count == r->capacity) return 0;
            r->packets[r->count++] = p;
        }
        if (r->parser.length > 10) return 0;
    }
    return 1;
}

/* Split schedules: 0 whole, 1 split at `at`, 2 byte by byte, 3 random chunk lengths. */
static int parse_with(parse_result *r, const uint8_t *data, size_t size, int schedule, size_t at) {
    size_t pos = 0;
    switch (schedule) {
    case 0: return feed(r, data, size);
    case 1: return feed(r, data, at) && feed(r, data + at, size - at);
    case 2:
        for (pos = 0; pos < size; ++pos)
            if (!feed(r, data + pos, 1)) return 0;
        return feed(r, data + size, 0);
    default:
        while (pos < size) {
            size_t n = (size_t)below(40);
            if (n > size - pos) n = size - pos;
            if (!feed(r, data + pos, n)) return 0;
            pos += n;
        }
        return 1;
    }
}

static int same_packet(const ss_wt901_packet *p, const packet_spec *s) {
    int k;
    if (p->type != s->type) return 0;
    for (k = 0; k < 4; ++k)
        if (p->word[k] != s->word[k]) return 0;
    return 1;
}

static int same_result(const parse_result *a, const parse_result *b) {
    size_t i;
    if (a->count != b->count || a->parser.packets != b->parser.packets ||
        a->parser.bytes_skipped != b->parser.bytes_skipped || a->parser.checksum_errors != b->parser.checksum_errors ||
        a->parser.unknown_types != b->parser.unknown_types || a->parser.length != b->parser.length)
        return 0;
    for (i = 0; i < a->count; ++i) { /* field by field: the struct has padding */
        const ss_wt901_packet *p = &a->packets[i], *q = &b->packets[i];
        if (p->type != q->type || memcmp(p->word, q->word, sizeof p->word) != 0 ||
            memcmp(p->data, q->data, sizeof p->data) != 0)
            return 0;
    }
    return 1;
}

/* ------------------------------------------------------------------ WT901: decoding */

static void test_datasheet_example(void) {
    /* Angle packet with yaw bytes YawL = 0x9C, YawH = 0x82: (short)0x829C = -32100,
     * -32100 / 32768 * 180 = -176.33 deg (docs/wt901.md). */
    /* checksum 0x55 + 0x53 + 0x9C + 0x82 = 0x1C6 -> 0xC6 */
    static const uint8_t b[11] = {0x55, 0x53, 0x00, 0x00, 0x00, 0x00, 0x9C, 0x82, 0x00, 0x00, 0xC6};
    ss_wt901_parser parser;
    ss_wt901_packet p;
    int complete = 0;
    size_t used;
    ss_real yaw_deg;
    ss_wt901_parser_initialise(&parser);
    used = ss_wt901_parse(&parser, b, sizeof b, &p, &complete);
    check(used == 11 && complete == 1, "datasheet example: used %zu complete %d, expected 11 1", used, complete);
    check(p.type == SS_WT901_ANGLE && p.word[2] == -32100, "datasheet example: type 0x%02X yaw raw %d, expected 0x53 -32100",
          p.type, p.word[2]);
    yaw_deg = (ss_real)p.word[2] * (ss_real)SS_WT901_DEG_PER_LSB;
    check(fabs((double)yaw_deg - (-176.33)) <= 0.01, "datasheet example: yaw %.5f deg, expected -176.33 +- 0.01",
          (double)yaw_deg);
    check(parser.packets == 1 && parser.bytes_skipped == 0 && parser.checksum_errors == 0 && parser.unknown_types == 0,
          "datasheet example: counters %u %u %u %u", (unsigned)parser.packets, (unsigned)parser.bytes_skipped,
          (unsigned)parser.checksum_errors, (unsigned)parser.unknown_types);
}

static void test_every_type(void) {
    /* One packet of each type with values whose scaled form is exact. */
    static const struct {
        uint8_t type;
        int16_t word[4];
        double scale; /* first three words */
        double expect[3];
        const char *name;
    } cases[] = {
        {SS_WT901_ACCEL, {16384, -8192, 2048, 2512}, SS_WT901_G_PER_LSB, {8.0, -4.0, 1.0}, "acceleration g"},
        {SS_WT901_GYRO, {16384, -32768, 32767, -1050}, SS_WT901_DPS_PER_LSB, {1000.0, -2000.0, 2000.0 * 32767.0 / 32768.0},
         "angular rate deg/s"},
        {SS_WT901_ANGLE, {16384, -16384, -32768, 0x2B3}, SS_WT901_DEG_PER_LSB, {90.0, -90.0, -180.0}, "angle deg"},
        {SS_WT901_MAG, {360, -105, 122, 3000}, 1.0, {360.0, -105.0, 122.0}, "magnetic field counts"},
        {SS_WT901_QUATERNION, {16384, -16384, 8192, -8192}, SS_WT901_QUATERNION_PER_LSB, {0.5, -0.5, 0.25}, "quaternion"},
    };
    size_t c;
    for (c = 0; c < sizeof cases / sizeof cases[0]; ++c) {
        packet_spec s;
        uint8_t b[11];
        ss_wt901_parser parser;
        ss_wt901_packet p;
        int complete = 0, k, words_ok = 1;
        s.type = cases[c].type;
        memcpy(s.word, cases[c].word, sizeof s.word);
        build_packet(&s, b);
        ss_wt901_parser_initialise(&parser);
        ss_wt901_parse(&parser, b, 11, &p, &complete);
        check(complete && same_packet(&p, &s), "type 0x%02X: packet not decoded as sent", s.type);
        for (k = 0; k < 8; ++k) words_ok &= p.data[k] == b[2 + k];
        check(words_ok, "type 0x%02X: data[] is not the raw payload", s.type);
        for (k = 0; k < 3; ++k) {
            const ss_real v = (ss_real)p.word[k] * (ss_real)cases[c].scale;
            check(fabs((double)v - cases[c].expect[k]) <= 1e-6 * fabs(cases[c].expect[k]) + 1e-9,
                  "type 0x%02X %s[%d]: %.9g, expected %.9g", s.type, cases[c].name, k, (double)v, cases[c].expect[k]);
        }
        if (s.type == SS_WT901_QUATERNION) {
            const ss_real w3 = (ss_real)p.word[3] * (ss_real)SS_WT901_QUATERNION_PER_LSB;
            check(w3 == (ss_real)-0.25, "quaternion z: %.9g, expected -0.25", (double)w3);
        } else if (s.type != SS_WT901_ANGLE) {
            check(p.word[3] == cases[c].word[3], "type 0x%02X: temperature raw %d, expected %d (raw / 100 degC)", s.type,
                  p.word[3], cases[c].word[3]);
        } else {
            check(p.word[3] == 0x2B3, "angle: version %d, expected %d", p.word[3], 0x2B3);
        }
        check(parser.unknown_types == 0 && parser.packets == 1, "type 0x%02X: counted as unknown", s.type);
    }
    { /* time: bytes YY MM DD hh mm ss msL msH */
        uint8_t b[11] = {0x55, 0x50, 24, 12, 31, 23, 59, 58, 0xE7, 0x03, 0};
        ss_wt901_parser parser;
        ss_wt901_packet p;
        int complete = 0;
        b[10] = sum10(b);
        ss_wt901_parser_initialise(&parser);
        ss_wt901_parse(&parser, b, 11, &p, &complete);
        check(complete && p.type == SS_WT901_TIME && p.data[0] == 24 && p.data[1] == 12 && p.data[2] == 31 &&
                  p.data[3] == 23 && p.data[4] == 59 && p.data[5] == 58 && p.data[6] + 256 * p.data[7] == 999,
              "time packet: 20%02u-%02u-%02u %02u:%02u:%02u.%03u, expected 2024-12-31 23:59:58.999",
              (unsigned)p.data[0], (unsigned)p.data[1], (unsigned)p.data[2], (unsigned)p.data[3], (unsigned)p.data[4],
              (unsigned)p.data[5], (unsigned)(p.data[6] + 256 * p.data[7]));
        check(p.word[0] == 24 + 256 * 12 && p.word[3] == 999, "time packet: words %d %d", p.word[0], p.word[3]);
    }
    { /* a well-formed packet of another type (0x55 port status, 0x56 pressure, 0x5F) */
        static const uint8_t other[3] = {0x55, 0x56, 0x5F};
        ss_wt901_parser parser;
        uint8_t stream[33];
        parse_result r;
        int k;
        for (k = 0; k < 3; ++k) {
            packet_spec s;
            s.type = other[k];
            s.word[0] = 0x5555;
            s.word[1] = 1;
            s.word[2] = -1;
            s.word[3] = (int16_t)k;
            build_packet(&s, stream + 11 * k);
        }
        result_init(&r, 8);
        feed(&r, stream, sizeof stream);
        parser = r.parser;
        check(r.count == 3 && r.packets[0].type == 0x55 && r.packets[1].type == 0x56 && r.packets[2].type == 0x5F,
              "unknown types: %zu packets returned, expected 3 (types 55 56 5F)", r.count);
        check(parser.unknown_types == 3 && parser.packets == 3 && parser.bytes_skipped == 0 && parser.checksum_errors == 0,
              "unknown types: counters packets %u unknown %u skipped %u errors %u, expected 3 3 0 0",
              (unsigned)parser.packets, (unsigned)parser.unknown_types, (unsigned)parser.bytes_skipped,
              (unsigned)parser.checksum_errors);
        result_free(&r);
    }
}

static void test_encode(void) {
    int i, bad = 0, k;
    for (i = 0; i < 20000; ++i) {
        packet_spec s = random_packet();
        uint8_t want[11], got[11];
        if (i == 0) {
            for (k = 0; k < 4; ++k) s.word[k] = (int16_t)(k % 2 ? 32767 : -32768);
        }
        s.type = (uint8_t)below(256);
        build_packet(&s, want);
        memset(got, 0xEE, sizeof got);
        ss_wt901_encode(s.type, s.word, got);
        if (memcmp(want, got, 11) != 0) ++bad;
    }
    check(bad == 0, "ss_wt901_encode: %d of 20000 packets differ from the hand-built bytes", bad);
}

/* ------------------------------------------------------------------ WT901: garbage and resync */

typedef struct {
    uint8_t *bytes;
    size_t size;
    packet_spec *packets;
    size_t count;
    size_t garbage;        /* bytes not in any packet */
    size_t garbage_headers; /* 0x55 bytes among them */
} stream;

static void stream_free(stream *s) {
    free(s->bytes);
    free(s->packets);
}

/*
 * `count` random packets, each after 0..max_garbage garbage bytes. With headers == 0 the
 * garbage holds no 0x55 at all; otherwise 0x55 (and 55 53 fake headers) are frequent, but a
 * garbage chunk is drawn again while any 11-byte window starting at one of its 0x55 bytes
 * has a valid checksum (it would be a real packet: ambiguous), so the expected result is
 * exact: every packet, bytes_skipped = garbage, checksum_errors = 0x55 bytes in garbage
 * (the parser tries each as a packet start and rejects it).
 */
static stream make_stream(size_t count, unsigned max_garbage, int headers) {
    stream s;
    size_t i;
    s.bytes = (uint8_t *)xmalloc(count * (11 + max_garbage));
    s.packets = (packet_spec *)xmalloc(count * sizeof *s.packets);
    s.size = s.garbage = s.garbage_headers = 0;
    s.count = count;
    for (i = 0; i < count; ++i) {
        uint8_t chunk[64 + 11];
        unsigned n, k, h;
        int ambiguous;
        s.packets[i] = random_packet();
        do {
            n = below(max_garbage + 1);
            h = 0;
            for (k = 0; k < n; ++k) {
                unsigned b = below(256);
                if (headers && below(4) == 0) b = 0x55;
                if (headers && k + 1 < n && below(16) == 0) {
                    chunk[k++] = 0x55;
                    b = 0x53;
                    ++h;
                }
                if (!headers) {
                    while (b == 0x55) b = below(256);
                }
                chunk[k] = (uint8_t)b;
                if (b == 0x55) ++h;
            }
            build_packet(&s.packets[i], chunk + n);
            ambiguous = 0;
            for (k = 0; k < n; ++k)
                if (chunk[k] == 0x55 && is_valid_window(chunk + k)) ambiguous = 1;
        } while (ambiguous);
        memcpy(s.bytes + s.size, chunk, n + 11);
        s.size += n + 11;
        s.garbage += n;
        s.garbage_headers += h;
    }
    return s;
}

static void check_stream(const char *what, const stream *s, int schedule) {
    parse_result r;
    size_t i, wrong = 0;
    int ok;
    result_init(&r, s->count + 16);
    ok = parse_with(&r, s->bytes, s->size, schedule, s->size / 3);
    check(ok, "%s (schedule %d): parser misbehaved (consumed too much, or no progress)", what, schedule);
    check(r.count == s->count, "%s (schedule %d): %zu packets, expected %zu", what, schedule, r.count, s->count);
    for (i = 0; i < r.count && i < s->count; ++i)
        if (!same_packet(&r.packets[i], &s->packets[i])) ++wrong;
    check(wrong == 0, "%s (schedule %d): %zu packets differ from those sent", what, schedule, wrong);
    check(r.parser.bytes_skipped == s->garbage, "%s (schedule %d): bytes_skipped %u, expected %zu (the garbage)", what,
          schedule, (unsigned)r.parser.bytes_skipped, s->garbage);
    check(r.parser.checksum_errors == s->garbage_headers,
          "%s (schedule %d): checksum_errors %u, expected %zu (0x55 bytes in the garbage)", what, schedule,
          (unsigned)r.parser.checksum_errors, s->garbage_headers);
    check(r.parser.packets == s->count && r.parser.length == 0, "%s (schedule %d): packets counter %u, %u bytes held",
          what, schedule, (unsigned)r.parser.packets, (unsigned)r.parser.length);
    result_free(&r);
}

static void test_garbage(void) {
    int schedule;
    stream plain, headers;
    g_rng = 1234;
    plain = make_stream(5000, 30, 0);
    headers = make_stream(5000, 40, 1);
    printf("info [%s] garbage streams: %zu bytes (%zu garbage), %zu bytes (%zu garbage, %zu of them 0x55)\n",
           BUILD_NAME, plain.size, plain.garbage, headers.size, headers.garbage, headers.garbage_headers);
    check(headers.garbage_headers > 1000, "garbage with headers: only %zu 0x55 bytes in the garbage",
          headers.garbage_headers);
    for (schedule = 0; schedule < 4; ++schedule) {
        check_stream("garbage without 0x55", &plain, schedule);
        check_stream("garbage with 0x55 and fake headers", &headers, schedule);
    }
    stream_free(&plain);
    stream_free(&headers);
}

/* A short stream with every hard case: garbage, fake headers, 0x55 in payloads, a packet
 * with a corrupted checksum, a truncated packet, an unknown type. Every split must agree. */
static void test_splits(void) {
    uint8_t bytes[400];
    size_t size = 0, at, i, j;
    parse_result whole;
    int disagree_2 = 0, disagree_3 = 0, bad_byte = 0, bad_random = 0, k;
    static const uint8_t garbage[] = {0x00, 0x55, 0x53, 0x01, 0xFF, 0x55, 0x55, 0x10};
    for (k = 0; k < 14; ++k) {
        packet_spec s;
        uint8_t b[11];
        s.type = (uint8_t)(k == 5 ? 0x56 : 0x50 + k % 5);
        s.word[0] = 0x5555;
        s.word[1] = (int16_t)(0x0055 + 0x100 * k);
        s.word[2] = (int16_t)-k;
        s.word[3] = 0x5553;
        build_packet(&s, b);
        if (k == 3) b[10] ^= 0x5A;           /* corrupted checksum */
        if (k == 8) memcpy(bytes + size, b, 6), size += 6; /* truncated copy first */
        if (k % 4 == 1) memcpy(bytes + size, garbage, sizeof garbage), size += sizeof garbage;
        memcpy(bytes + size, b, 11);
        size += 11;
    }
    memcpy(bytes + size, garbage, 5); /* ends inside a candidate */
    size += 5;
    result_init(&whole, 64);
    feed(&whole, bytes, size);
    printf("info [%s] split stream: %zu bytes, %zu packets, skipped %u, checksum errors %u, held %u\n", BUILD_NAME, size,
           whole.count, (unsigned)whole.parser.bytes_skipped, (unsigned)whole.parser.checksum_errors,
           (unsigned)whole.parser.length);
    check(whole.count == 13, "split stream: %zu packets in one call, expected 13 (14 sent, one corrupted)", whole.count);
    check(whole.parser.unknown_types == 1, "split stream: unknown_types %u, expected 1",
          (unsigned)whole.parser.unknown_types);
    check(whole.parser.bytes_skipped + whole.parser.length + 11u * whole.count == size,
          "split stream: skipped %u + held %u + 11 x %zu packets != %zu bytes fed", (unsigned)whole.parser.bytes_skipped,
          (unsigned)whole.parser.length, whole.count, size);
    for (at = 0; at <= size; ++at) {
        parse_result r;
        result_init(&r, 64);
        if (!parse_with(&r, bytes, size, 1, at) || !same_result(&r, &whole)) ++disagree_2;
        result_free(&r);
    }
    check(disagree_2 == 0, "split stream: %d of %zu two-part splits differ from one call", disagree_2, size + 1);
    for (i = 0; i <= size; i += 3) {
        for (j = i; j <= size; ++j) {
            parse_result r;
            result_init(&r, 64);
            if (!feed(&r, bytes, i) || !feed(&r, bytes + i, j - i) || !feed(&r, bytes + j, size - j) ||
                !same_result(&r, &whole))
                ++disagree_3;
            result_free(&r);
        }
    }
    check(disagree_3 == 0, "split stream: %d three-part splits differ from one call", disagree_3);
    {
        parse_result r;
        result_init(&r, 64);
        if (!parse_with(&r, bytes, size, 2, 0) || !same_result(&r, &whole)) bad_byte = 1;
        result_free(&r);
    }
    check(!bad_byte, "split stream: byte-by-byte feeding differs from one call");
    for (k = 0; k < 200; ++k) {
        parse_result r;
        result_init(&r, 64);
        if (!parse_with(&r, bytes, size, 3, 0) || !same_result(&r, &whole)) ++bad_random;
        result_free(&r);
    }
    check(bad_random == 0, "split stream: %d of 200 random chunkings differ from one call", bad_random);
    result_free(&whole);
}

static void test_corrupted(void) {
    /* Payloads without 0x55, so the expected counts are exact. */
    packet_spec a = {0x53, {100, 200, 300, 400}}, b = {0x59, {16000, 0, 0, 1}}, c = {0x51, {-1, -2, -3, 2500}};
    uint8_t bytes[11 * 4 + 6];
    int variant;
    for (variant = 0; variant < 3; ++variant) {
        parse_result r;
        size_t size = 0;
        const char *what[3] = {"checksum byte corrupted", "payload byte corrupted", "packet cut after 6 bytes"};
        build_packet(&a, bytes);
        build_packet(&b, bytes + 11);
        build_packet(&c, bytes + 22);
        if (variant == 0) bytes[21] ^= 0x01;
        if (variant == 1) bytes[15] ^= 0x40;
        size = 33;
        if (variant == 2) { /* b cut short: a, 6 bytes of b, c */
            memmove(bytes + 17, bytes + 22, 11);
            size = 28;
        }
        result_init(&r, 8);
        feed(&r, bytes, size);
        check(r.count == 2 && same_packet(&r.packets[0], &a) && same_packet(&r.packets[1], &c),
              "%s: %zu packets, expected the two good ones", what[variant], r.count);
        check(r.parser.checksum_errors == 1, "%s: checksum_errors %u, expected 1", what[variant],
              (unsigned)r.parser.checksum_errors);
        check(r.parser.bytes_skipped == (variant == 2 ? 6u : 11u), "%s: bytes_skipped %u, expected %u", what[variant],
              (unsigned)r.parser.bytes_skipped, variant == 2 ? 6u : 11u);
        result_free(&r);
    }
    { /* many corrupted packets in a long stream: each counted, each following one recovered */
        const size_t count = 3000;
        uint8_t *s = (uint8_t *)xmalloc(11 * count);
        packet_spec *sent = (packet_spec *)xmalloc(count * sizeof *sent);
        size_t i, corrupted = 0, good = 0, wrong = 0, g = 0;
        parse_result r;
        g_rng = 99;
        for (i = 0; i < count; ++i) {
            int k;
            sent[i] = random_packet();
            for (k = 0; k < 4; ++k) { /* no 0x55 in any payload: exact counts */
                unsigned u = (unsigned)(uint16_t)sent[i].word[k];
                if ((u & 0xFFu) == 0x55u) u ^= 0x01u;
                if ((u >> 8) == 0x55u) u ^= 0x100u;
                sent[i].word[k] = (int16_t)(u >= 32768u ? (long)u - 65536L : (long)u);
            }
            build_packet(&sent[i], s + 11 * i);
            if (i % 7 == 3) {
                s[11 * i + 10] = (uint8_t)(s[11 * i + 10] + 1 + below(200));
                if (s[11 * i + 10] == 0x55) s[11 * i + 10] = 0x56;
                ++corrupted;
            }
        }
        result_init(&r, count);
        feed(&r, s, 11 * count);
        for (i = 0; i < count; ++i) {
            if (i % 7 == 3) continue;
            ++good;
            if (g >= r.count || !same_packet(&r.packets[g], &sent[i])) ++wrong;
            ++g;
        }
        check(r.count == good && wrong == 0, "corrupted stream: %zu packets (%zu wrong), expected %zu", r.count, wrong,
              good);
        check(r.parser.checksum_errors == corrupted && r.parser.bytes_skipped == 11 * corrupted,
              "corrupted stream: checksum_errors %u skipped %u, expected %zu and %zu", (unsigned)r.parser.checksum_errors,
              (unsigned)r.parser.bytes_skipped, corrupted, 11 * corrupted);
        result_free(&r);
        free(s);
        free(sent);
    }
}

static void test_header_in_payload(void) {
    /* Back to back, with 0x55 everywhere in the payloads: nothing skipped. */
    static const int16_t words[5][4] = {{0x5555, 0x5555, 0x5555, 0x5555},
                                        {0x0055, 0x5500, 0x5553, 0x5355},
                                        {-32768, 0x5555, 32767, 0x0055},
                                        {0x5555, 0x5353, 0x5555, 0x5353},
                                        {0x5500, 0x0000, 0x0000, 0x0000}};
    uint8_t bytes[11 * 10];
    packet_spec sent[10];
    parse_result r;
    int k, ok = 1;
    for (k = 0; k < 10; ++k) {
        sent[k].type = (uint8_t)(k % 2 ? 0x53 : 0x55);
        memcpy(sent[k].word, words[k % 5], sizeof sent[k].word);
        build_packet(&sent[k], bytes + 11 * k);
    }
    result_init(&r, 16);
    feed(&r, bytes, sizeof bytes);
    for (k = 0; k < 10 && k < (int)r.count; ++k) ok &= same_packet(&r.packets[k], &sent[k]);
    check(r.count == 10 && ok, "0x55 in payloads: %zu packets, expected 10 as sent", r.count);
    check(r.parser.bytes_skipped == 0 && r.parser.checksum_errors == 0, "0x55 in payloads: skipped %u errors %u",
          (unsigned)r.parser.bytes_skipped, (unsigned)r.parser.checksum_errors);
    result_free(&r);
    /* Starting in the middle of the first packet, at each offset: every later packet comes through. */
    for (k = 1; k < 11; ++k) {
        int good = 1, j;
        size_t skipped_ok;
        result_init(&r, 16);
        feed(&r, bytes + k, sizeof bytes - (size_t)k);
        /* Windows starting at 0x55 bytes in the partial packet are not valid packets here: */
        skipped_ok = 1;
        for (j = k; j < 11; ++j)
            if (bytes[j] == 0x55 && is_valid_window(bytes + j)) skipped_ok = 0;
        if (!skipped_ok) { /* would be ambiguous; the words above were chosen so that it is not */
            check(0, "0x55 in payloads: offset %d would be ambiguous", k);
            result_free(&r);
            continue;
        }
        for (j = 1; j < 10 && j - 1 < (int)r.count; ++j) good &= same_packet(&r.packets[j - 1], &sent[j]);
        check(r.count == 9 && good, "start at byte %d of a packet: %zu packets, expected the 9 after it", k, r.count);
        check(r.parser.bytes_skipped == (uint32_t)(11 - k), "start at byte %d: bytes_skipped %u, expected %d", k,
              (unsigned)r.parser.bytes_skipped, 11 - k);
        result_free(&r);
    }
}

static void test_parser_arguments(void) {
    ss_wt901_parser parser;
    ss_wt901_packet p;
    uint8_t b[11];
    packet_spec s = {0x53, {1, 2, 3, 4}};
    int complete = 7;
    size_t n;
    build_packet(&s, b);
    ss_wt901_parser_initialise(&parser);
    n = ss_wt901_parse(NULL, b, 11, &p, &complete);
    check(n == 0 && complete == 0, "NULL parser: consumed %zu, complete %d", n, complete);
    n = ss_wt901_parse(&parser, NULL, 11, &p, &complete);
    check(n == 0 && complete == 0, "NULL data with size 11: consumed %zu", n);
    n = ss_wt901_parse(&parser, NULL, 0, &p, &complete);
    check(n == 0 && complete == 0, "NULL data with size 0: consumed %zu", n);
    n = ss_wt901_parse(&parser, b, 11, NULL, &complete);
    check(n == 0 && complete == 0, "NULL packet: consumed %zu", n);
    n = ss_wt901_parse(&parser, b, 11, &p, NULL);
    check(n == 0 && parser.packets == 0, "NULL complete: consumed %zu", n);
    ss_wt901_parser_initialise(NULL); /* must not crash */
    /* A corrupted state (length out of range) is repaired, never used to index the buffer. */
    parser.length = 200;
    n = ss_wt901_parse(&parser, b, 11, &p, &complete);
    check(n == 11 && complete == 1 && same_packet(&p, &s), "corrupted parser state: packet not recovered");
    parser.length = 5;
    parser.buffer[0] = 0x00;
    n = ss_wt901_parse(&parser, b, 11, &p, &complete);
    check(n == 11 && complete == 1 && same_packet(&p, &s), "parser state without header: packet not recovered");
    /* Counters and buffer reset. */
    ss_wt901_parse(&parser, b, 4, &p, &complete);
    ss_wt901_parser_initialise(&parser);
    check(parser.length == 0 && parser.packets == 0 && parser.bytes_skipped == 0 && parser.checksum_errors == 0 &&
              parser.unknown_types == 0,
          "ss_wt901_parser_initialise leaves state behind");
    /* One call returns at most one packet and reports how far it got. */
    {
        uint8_t two[22];
        memcpy(two, b, 11);
        memcpy(two + 11, b, 11);
        n = ss_wt901_parse(&parser, two, 22, &p, &complete);
        check(n == 11 && complete == 1, "two packets in one call: first call consumed %zu (expected 11)", n);
        n = ss_wt901_parse(&parser, two + 11, 11, &p, &complete);
        check(n == 11 && complete == 1 && parser.packets == 2, "two packets: second call consumed %zu", n);
    }
}

/* ------------------------------------------------------------------ WT901 commands */

static void test_commands(void) {
    static const struct {
        uint8_t reg;
        uint16_t value;
        uint8_t bytes[5];
        const char *what;
    } cases[] = {
        {SS_WT901_REG_KEY, SS_WT901_KEY_UNLOCK, {0xFF, 0xAA, 0x69, 0x88, 0xB5}, "unlock"},
        {SS_WT901_REG_SAVE, SS_WT901_SAVE_CONFIGURATION, {0xFF, 0xAA, 0x00, 0x00, 0x00}, "save"},
        {SS_WT901_REG_SAVE, SS_WT901_SAVE_RESTART, {0xFF, 0xAA, 0x00, 0xFF, 0x00}, "restart"},
        {SS_WT901_REG_RRATE, SS_WT901_RATE_10HZ, {0xFF, 0xAA, 0x03, 0x06, 0x00}, "rate 10 Hz"},
        {SS_WT901_REG_RRATE, SS_WT901_RATE_100HZ, {0xFF, 0xAA, 0x03, 0x09, 0x00}, "rate 100 Hz"},
        {SS_WT901_REG_RRATE, SS_WT901_RATE_200HZ, {0xFF, 0xAA, 0x03, 0x0B, 0x00}, "rate 200 Hz"},
        {SS_WT901_REG_RSW, SS_WT901_RSW_ANGLE | SS_WT901_RSW_QUATERNION, {0xFF, 0xAA, 0x02, 0x08, 0x02},
         "output angle + quaternion"},
        {SS_WT901_REG_RSW, SS_WT901_RSW_ACCEL | SS_WT901_RSW_GYRO | SS_WT901_RSW_ANGLE | SS_WT901_RSW_MAG,
         {0xFF, 0xAA, 0x02, 0x1E, 0x00}, "output factory default"},
        {SS_WT901_REG_CALSW, SS_WT901_CALSW_ACCEL, {0xFF, 0xAA, 0x01, 0x01, 0x00}, "accelerometer calibration"},
        {SS_WT901_REG_CALSW, SS_WT901_CALSW_MAG, {0xFF, 0xAA, 0x01, 0x07, 0x00}, "magnetometer calibration start"},
        {SS_WT901_REG_CALSW, SS_WT901_CALSW_NORMAL, {0xFF, 0xAA, 0x01, 0x00, 0x00}, "calibration end"},
        {SS_WT901_REG_CALSW, SS_WT901_CALSW_ZERO_YAW, {0xFF, 0xAA, 0x01, 0x04, 0x00}, "zero yaw"},
        {0x05, 0xFFFF, {0xFF, 0xAA, 0x05, 0xFF, 0xFF}, "int16 -1 in a bias register"},
    };
    size_t c;
    for (c = 0; c < sizeof cases / sizeof cases[0]; ++c) {
        uint8_t out[5] = {0, 0, 0, 0, 0};
        ss_wt901_command(cases[c].reg, cases[c].value, out);
        check(memcmp(out, cases[c].bytes, 5) == 0, "command %s: %02X %02X %02X %02X %02X, expected %02X %02X %02X %02X %02X",
              cases[c].what, out[0], out[1], out[2], out[3], out[4], cases[c].bytes[0], cases[c].bytes[1],
              cases[c].bytes[2], cases[c].bytes[3], cases[c].bytes[4]);
    }
    check(SS_WT901_RSW_ANGLE == 1u << (SS_WT901_ANGLE - 0x50) && SS_WT901_RSW_QUATERNION == 1u << (SS_WT901_QUATERNION - 0x50) &&
              SS_WT901_RSW_TIME == 1u << (SS_WT901_TIME - 0x50),
          "RSW bits are not 1 << (type - 0x50)");
}

/* ------------------------------------------------------------------ CAN */

static void expect_frame_bytes(const char *what, const ss_can_frame *f, uint32_t id, const uint8_t bytes[8]) {
    check(f->id == id && f->dlc == 8 && memcmp(f->data, bytes, 8) == 0,
          "%s: id 0x%03X dlc %u data %02X %02X %02X %02X %02X %02X %02X %02X, expected id 0x%03X dlc 8 data %02X %02X "
          "%02X %02X %02X %02X %02X %02X",
          what, (unsigned)f->id, (unsigned)f->dlc, (unsigned)f->data[0], (unsigned)f->data[1], (unsigned)f->data[2],
          (unsigned)f->data[3], (unsigned)f->data[4], (unsigned)f->data[5], (unsigned)f->data[6], (unsigned)f->data[7],
          (unsigned)id, (unsigned)bytes[0], (unsigned)bytes[1], (unsigned)bytes[2], (unsigned)bytes[3],
          (unsigned)bytes[4], (unsigned)bytes[5], (unsigned)bytes[6], (unsigned)bytes[7]);
}

static void test_can_layout(void) {
    ss_can_message m;
    ss_can_frame f;
    static const uint8_t euler[8] = {0x01, 0x00, 0xFE, 0xFF, 0x9C, 0x82, 0x07, 0x03};
    static const uint8_t quat[8] = {0xFF, 0x7F, 0x00, 0x80, 0x00, 0x40, 0x00, 0x00};
    static const uint8_t accel[8] = {0x00, 0x08, 0x00, 0x00, 0x00, 0xF8, 0xFF, 0x00};
    memset(&m, 0, sizeof m);
    m.kind = SS_CAN_EULER;
    m.node = 5;
    m.raw[0] = 1;
    m.raw[1] = -2;
    m.raw[2] = -32100;
    m.raw[3] = 1234; /* not in an Euler frame */
    m.counter = 7;
    m.status = SS_CAN_STATUS_SENSOR_TIMEOUT | SS_CAN_STATUS_CHECKSUM_ERRORS;
    check(ss_can_pack(&m, &f) == SS_OK, "pack euler node 5");
    expect_frame_bytes("euler node 5", &f, 0x105, euler);
    m.kind = SS_CAN_QUATERNION;
    m.node = 63;
    m.raw[0] = 32767;
    m.raw[1] = -32768;
    m.raw[2] = 16384;
    m.raw[3] = 0;
    check(ss_can_pack(&m, &f) == SS_OK, "pack quaternion node 63");
    expect_frame_bytes("quaternion node 63", &f, 0x17F, quat);
    m.kind = SS_CAN_GYRO;
    m.node = 0;
    check(ss_can_pack(&m, &f) == SS_OK && f.id == 0x180, "gyro node 0: id 0x%03X, expected 0x180", (unsigned)f.id);
    m.kind = SS_CAN_ACCEL;
    m.node = 20;
    m.raw[0] = 2048; /* 1 g */
    m.raw[1] = 0;
    m.raw[2] = -2048;
    m.counter = 255;
    m.status = 0;
    check(ss_can_pack(&m, &f) == SS_OK, "pack accel node 20");
    expect_frame_bytes("accel node 20", &f, 0x1D4, accel);
}

static void test_can_roundtrip(void) {
    int kind, node, i, bad = 0, runs = 0;
    static const int16_t extremes[4] = {-32768, 32767, 0, -1};
    g_rng = 4321;
    for (kind = 0; kind < 4; ++kind) {
        for (node = 0; node < 64; ++node) {
            for (i = 0; i < 40; ++i) {
                ss_can_message m, back;
                ss_can_frame f;
                int k, words = kind == SS_CAN_QUATERNION ? 4 : 3, same;
                memset(&m, 0, sizeof m);
                m.kind = (ss_can_kind)kind;
                m.node = (uint8_t)node;
                for (k = 0; k < words; ++k)
                    m.raw[k] = i < 16 ? extremes[(i >> k) % 4] /* all combinations of extremes */
                                      : (int16_t)((long)below(65536) - 32768);
                if (i == 0)
                    for (k = 0; k < words; ++k) m.raw[k] = -32768;
                if (i == 1)
                    for (k = 0; k < words; ++k) m.raw[k] = 32767;
                if (kind != SS_CAN_QUATERNION) {
                    m.counter = (uint8_t)(i == 2 ? 255 : below(256));
                    m.status = (uint8_t)(i == 3 ? 255 : below(8));
                }
                memset(&back, 0x5A, sizeof back);
                same = ss_can_pack(&m, &f) == SS_OK && f.dlc == 8 &&
                       f.id == 0x100u + 0x40u * (unsigned)kind + (unsigned)node && ss_can_unpack(&f, &back) == SS_OK &&
                       back.kind == m.kind && back.node == m.node && back.counter == m.counter &&
                       back.status == m.status;
                for (k = 0; k < 4; ++k) same = same && back.raw[k] == (k < words ? m.raw[k] : 0);
                if (!same) ++bad;
                ++runs;
            }
        }
    }
    check(bad == 0, "CAN pack/unpack round trip: %d of %d messages (4 kinds x 64 nodes x 40) differ", bad, runs);
}

static void test_can_rejects(void) {
    ss_can_message m, untouched;
    ss_can_frame f;
    int node, bad = 0, dlc;
    static const uint32_t foreign[] = {0x000, 0x0FF, 0x200, 0x201, 0x7FF, 0x80, 0x18FF0100u, 0xFFFFFFFFu};
    size_t i;
    memset(&m, 0, sizeof m);
    m.kind = SS_CAN_EULER;
    for (node = 64; node < 256; ++node) {
        m.node = (uint8_t)node;
        memset(&f, 0x11, sizeof f);
        if (ss_can_pack(&m, &f) != SS_ERROR_ARGUMENT || f.id != 0x11111111u) ++bad;
    }
    check(bad == 0, "ss_can_pack: %d of the nodes 64..255 not rejected (or frame touched)", bad);
    m.node = 1;
    m.kind = (ss_can_kind)4;
    check(ss_can_pack(&m, &f) == SS_ERROR_ARGUMENT, "ss_can_pack: kind 4 not rejected");
    check(ss_can_pack(NULL, &f) == SS_ERROR_ARGUMENT && ss_can_pack(&m, NULL) == SS_ERROR_ARGUMENT,
          "ss_can_pack: NULL not rejected");
    memset(&untouched, 0x77, sizeof untouched);
    for (i = 0; i < sizeof foreign / sizeof foreign[0]; ++i) {
        ss_can_message got = untouched;
        memset(&f, 0, sizeof f);
        f.id = foreign[i];
        f.dlc = 8;
        check(ss_can_unpack(&f, &got) == SS_ERROR_ARGUMENT && memcmp(&got, &untouched, sizeof got) == 0,
              "ss_can_unpack: id 0x%X not rejected as unknown (or message touched)", (unsigned)foreign[i]);
    }
    for (dlc = 0; dlc < 16; ++dlc) {
        ss_can_message got = untouched;
        if (dlc == 8) continue;
        memset(&f, 0, sizeof f);
        f.id = 0x145;
        f.dlc = (uint8_t)dlc;
        check(ss_can_unpack(&f, &got) == SS_ERROR_RANGE && memcmp(&got, &untouched, sizeof got) == 0,
              "ss_can_unpack: DLC %d not rejected with SS_ERROR_RANGE (or message touched)", dlc);
    }
    f.id = 0x105;
    f.dlc = 8;
    check(ss_can_unpack(NULL, &m) == SS_ERROR_ARGUMENT && ss_can_unpack(&f, NULL) == SS_ERROR_ARGUMENT,
          "ss_can_unpack: NULL not rejected");
}

static void test_witmotion(void) {
    ss_can_frame f;
    uint8_t type, t;
    int16_t w[3];
    for (type = 0x51; type <= 0x54; ++type) {
        static const uint8_t payload[6] = {0x9C, 0x82, 0xFF, 0x7F, 0x00, 0x80};
        memset(&f, 0, sizeof f);
        f.id = 0x50;
        f.dlc = 8;
        f.data[0] = 0x55;
        f.data[1] = type;
        memcpy(f.data + 2, payload, 6);
        t = 0;
        check(ss_can_unpack_witmotion(&f, &t, w) == SS_OK && t == type && w[0] == -32100 && w[1] == 32767 &&
                  w[2] == -32768,
              "WitMotion frame 55 %02X: type %02X words %d %d %d, expected -32100 32767 -32768", type, t, w[0], w[1],
              w[2]);
    }
    {
        static const struct {
            uint8_t dlc, b0, b1;
            const char *what;
        } bad[] = {{8, 0x55, 0x50, "type 0x50"}, {8, 0x55, 0x55, "type 0x55"}, {8, 0x55, 0x59, "type 0x59"},
                   {8, 0x54, 0x53, "first byte 0x54"}, {7, 0x55, 0x53, "DLC 7"}, {0, 0x55, 0x53, "DLC 0"},
                   {9, 0x55, 0x53, "DLC 9"}};
        size_t i;
        for (i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
            int16_t keep[3] = {11, 22, 33};
            memset(&f, 0, sizeof f);
            f.dlc = bad[i].dlc;
            f.data[0] = bad[i].b0;
            f.data[1] = bad[i].b1;
            t = 0xEE;
            check(ss_can_unpack_witmotion(&f, &t, keep) == SS_ERROR_ARGUMENT && t == 0xEE && keep[0] == 11 &&
                      keep[2] == 33,
                  "WitMotion frame with %s not rejected (or outputs touched)", bad[i].what);
        }
        check(ss_can_unpack_witmotion(NULL, &t, w) == SS_ERROR_ARGUMENT, "WitMotion: NULL frame not rejected");
    }
}

/* ------------------------------------------------------------------ testdata/wt901 */

static uint8_t *read_file(const char *path, size_t *size) {
    FILE *f = fopen(path, "rb");
    uint8_t *data;
    long n;
    if (f == NULL) return NULL;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    data = (uint8_t *)xmalloc((size_t)(n > 0 ? n : 1));
    *size = fread(data, 1, (size_t)n, f);
    fclose(f);
    return data;
}

/* One capture: NAME.bin decodes to the packets of NAME.csv with the counters of captures.csv. */
static void test_capture(const char *name, unsigned packets, unsigned skipped, unsigned errors, unsigned unknown) {
    char path[512], line[512];
    size_t size = 0, row = 0, wrong = 0;
    uint8_t *bytes;
    FILE *csv;
    parse_result r;
    int schedule;
    snprintf(path, sizeof path, "%s/wt901/%s.bin", SS_TESTDATA_DIR, name);
    bytes = read_file(path, &size);
    if (!check(bytes != NULL, "cannot read %s", path)) return;
    snprintf(path, sizeof path, "%s/wt901/%s.csv", SS_TESTDATA_DIR, name);
    csv = fopen(path, "r");
    if (!check(csv != NULL, "cannot read %s", path)) {
        free(bytes);
        return;
    }
    result_init(&r, size / 11 + 1);
    feed(&r, bytes, size);
    if (fgets(line, sizeof line, csv) == NULL) line[0] = 0;
    check(strncmp(line, "t_s,offset,type,w0,w1,w2,w3,v0,v1,v2,v3", 39) == 0, "%s: unexpected header %s", path, line);
    while (fgets(line, sizeof line, csv) != NULL) {
        double t_s, v[4];
        long offset;
        int type, w[4], k, same;
        if (sscanf(line, "%lf,%ld,%d,%d,%d,%d,%d,%lf,%lf,%lf,%lf", &t_s, &offset, &type, &w[0], &w[1], &w[2], &w[3],
                   &v[0], &v[1], &v[2], &v[3]) != 11) {
            check(0, "%s:%zu: cannot read the row", path, row + 2);
            break;
        }
        same = row < r.count && r.packets[row].type == type && offset >= 0 && (size_t)offset + 11 <= size &&
               bytes[offset] == 0x55 && bytes[offset + 1] == type;
        for (k = 0; k < 4; ++k) same = same && row < r.count && r.packets[row].word[k] == w[k];
        if (!same) ++wrong;
        ++row;
    }
    fclose(csv);
    check(row == packets && r.count == packets && wrong == 0, "%s: %zu packets decoded, %zu rows, %zu differ (expected %u)",
          name, r.count, row, wrong, packets);
    check(r.parser.bytes_skipped == skipped && r.parser.checksum_errors == errors && r.parser.unknown_types == unknown,
          "%s: skipped %u checksum errors %u unknown %u, expected %u %u %u", name, (unsigned)r.parser.bytes_skipped,
          (unsigned)r.parser.checksum_errors, (unsigned)r.parser.unknown_types, skipped, errors, unknown);
    for (schedule = 2; schedule < 4; ++schedule) {
        parse_result s;
        result_init(&s, size / 11 + 1);
        parse_with(&s, bytes, size, schedule, 0);
        check(same_result(&s, &r), "%s: %s feeding differs from one call", name,
              schedule == 2 ? "byte-by-byte" : "random-chunk");
        result_free(&s);
    }
    printf("info [%s] testdata %s: %zu bytes, %zu packets, skipped %u, checksum errors %u\n", BUILD_NAME, name, size,
           r.count, (unsigned)r.parser.bytes_skipped, (unsigned)r.parser.checksum_errors);
    result_free(&r);
    free(bytes);
}

static void test_testdata(void) {
    char path[512], line[512];
    FILE *f;
    int captures = 0;
    snprintf(path, sizeof path, "%s/wt901/captures.csv", SS_TESTDATA_DIR);
    f = fopen(path, "r");
    if (!check(f != NULL, "cannot read %s", path)) return;
    if (fgets(line, sizeof line, f) == NULL) line[0] = 0;
    check(strncmp(line, "name,bytes,packets,bytes_skipped,checksum_errors,unknown_types", 61) == 0,
          "%s: unexpected header %s", path, line);
    while (fgets(line, sizeof line, f) != NULL) {
        char name[128];
        unsigned bytes, packets, skipped, errors, unknown;
        if (sscanf(line, "%127[^,],%u,%u,%u,%u,%u", name, &bytes, &packets, &skipped, &errors, &unknown) != 6) {
            check(0, "%s: cannot read %s", path, line);
            continue;
        }
        test_capture(name, packets, skipped, errors, unknown);
        ++captures;
    }
    fclose(f);
    check(captures >= 2, "%s: %d captures listed, expected at least 2", path, captures);
}

int main(void) {
    setvbuf(stdout, NULL, _IOLBF, 0); /* lines reach ctest even if a sanitizer ends the run */
    printf("snakesense sensor codec tests, %s build, testdata %s\n", BUILD_NAME, SS_TESTDATA_DIR);
    test_datasheet_example();
    test_every_type();
    test_encode();
    test_garbage();
    test_splits();
    test_corrupted();
    test_header_in_payload();
    test_parser_arguments();
    test_commands();
    test_can_layout();
    test_can_roundtrip();
    test_can_rejects();
    test_witmotion();
    test_testdata();
    return check_summary();
}
