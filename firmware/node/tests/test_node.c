/*
 * Host tests of the node firmware: WT901 byte streams in (built here with ss_wt901_encode, with
 * byte arrival times of a 115200 baud line, and the recorded captures in testdata/wt901 when
 * present), fed through the host HAL in chunks of random sizes on a simulated millisecond clock;
 * the CAN frames out are checked byte by byte against the packets that went in.
 * Prints "N passed, N failed" last; exit status 1 on any failure.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "node.h"
#include "node_hal_host.h"

#ifndef SS_TESTDATA_DIR
#define SS_TESTDATA_DIR "testdata"
#endif

/* ---------------------------------------------------------------- checks */

static int current_failures;

static void fail_at(int line, const char *format, ...)
{
    va_list args;
    if (current_failures < 12) {
        fprintf(stderr, "    line %d: ", line);
        va_start(args, format);
        vfprintf(stderr, format, args);
        va_end(args);
        fputc('\n', stderr);
    }
    current_failures++;
}

#define CHECK(cond, ...)                        \
    do {                                        \
        if (!(cond)) {                          \
            fail_at(__LINE__, __VA_ARGS__);     \
        }                                       \
    } while (0)

/* Checks in loops stop at the first failure (the message names the index). */
#define CHECK_OR_BREAK(cond, ...)               \
    if (!(cond)) {                              \
        fail_at(__LINE__, __VA_ARGS__);         \
        break;                                  \
    }

/* ---------------------------------------------------------------- random numbers */

static uint32_t rng_state = 12345u;

static uint32_t rnd(void)
{
    uint32_t x = rng_state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    rng_state = x;
    return x;
}

static int16_t rnd_word(void)
{
    switch (rnd() % 16u) { /* the extremes and the signs' edges now and then */
    case 0: return (int16_t)-32768;
    case 1: return 32767;
    case 2: return 0;
    case 3: return -1;
    default: return (int16_t)((int32_t)(rnd() % 65536u) - 32768);
    }
}

/* ---------------------------------------------------------------- WT901 streams with timing */

#define MAX_PACKETS 8192
#define MAX_BYTES (MAX_PACKETS * SS_WT901_PACKET_SIZE + 8192)
#define BYTE_US (10.0 * 1e6 / 115200.0) /* 8N1 at 115200 baud: 86.8 us a byte */

typedef struct {
    uint8_t type;
    int16_t word[4];
    size_t end;      /* index one past its last byte */
    int corrupt;     /* its checksum was broken: the node must never see it */
} packet_record;

typedef struct {
    uint8_t bytes[MAX_BYTES];
    double arrival_us[MAX_BYTES]; /* when the byte's stop bit ends */
    size_t size;
    packet_record packets[MAX_PACKETS];
    size_t count;
    double clock_us; /* when the line is free for the next byte */
} stream_t;

static stream_t stream;

static void stream_reset(void)
{
    stream.size = 0;
    stream.count = 0;
    stream.clock_us = 0.0;
}

static void put_byte(uint8_t byte)
{
    if (stream.size >= MAX_BYTES) {
        fprintf(stderr, "test stream too long\n");
        exit(2);
    }
    stream.clock_us += BYTE_US;
    stream.bytes[stream.size] = byte;
    stream.arrival_us[stream.size] = stream.clock_us;
    stream.size++;
}

/* The line is idle until t_us (the WT901 sends each output cycle as a burst). */
static void idle_until(double t_us)
{
    if (stream.clock_us < t_us) {
        stream.clock_us = t_us;
    }
}

/* Append one packet. A corrupted one has no 0x55 after its header (words and broken checksum
 * included), so the resync after it cannot stumble on a false header that happens to pass its
 * checksum (1 in 256): the test knows exactly which packets the node must see. */
static packet_record *put_packet(uint8_t type, const int16_t *word_or_null, int corrupt)
{
    uint8_t out[SS_WT901_PACKET_SIZE];
    packet_record *p;
    int k, retry;
    if (stream.count >= MAX_PACKETS) {
        fprintf(stderr, "too many test packets\n");
        exit(2);
    }
    p = &stream.packets[stream.count++];
    p->type = type;
    do {
        for (k = 0; k < 4; ++k) {
            p->word[k] = word_or_null != NULL ? word_or_null[k] : rnd_word();
        }
        ss_wt901_encode(type, p->word, out);
        retry = 0;
        if (corrupt) {
            out[SS_WT901_PACKET_SIZE - 1] ^= 0x5Au;
            retry = word_or_null == NULL && memchr(out + 1, SS_WT901_HEADER, SS_WT901_PACKET_SIZE - 1) != NULL;
        }
    } while (retry);
    p->corrupt = corrupt;
    for (k = 0; k < SS_WT901_PACKET_SIZE; ++k) {
        put_byte(out[k]);
    }
    p->end = stream.size;
    return p;
}

/* Bytes without 0x55: garbage the parser must skip. */
static void put_garbage(size_t n)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        uint8_t b = (uint8_t)(rnd() & 0xFFu);
        put_byte(b == SS_WT901_HEADER ? 0x00u : b);
    }
}

/* One WT901 output cycle at 100 Hz starting at cycle * 10 ms: acceleration, angular rate,
 * angle, quaternion (the sensor's order). corrupt_type: that packet of the cycle is corrupted. */
static void put_cycle(double start_us, uint8_t corrupt_type)
{
    static const uint8_t types[4] = {SS_WT901_ACCEL, SS_WT901_GYRO, SS_WT901_ANGLE, SS_WT901_QUATERNION};
    int k;
    idle_until(start_us);
    for (k = 0; k < 4; ++k) {
        put_packet(types[k], NULL, types[k] == corrupt_type);
    }
}

static void put_cycles(size_t first, size_t count)
{
    size_t c;
    for (c = first; c < first + count; ++c) {
        put_cycle((double)c * 10000.0, 0);
    }
}

/* ---------------------------------------------------------------- running the node */

#define MAX_FRAMES 16384

static ss_can_frame frames[MAX_FRAMES];
static uint32_t frame_ms[MAX_FRAMES];

typedef struct {
    uint32_t base_ms;   /* now_ms = base_ms + simulated ms (wraps) */
    uint32_t step_min_ms;
    uint32_t step_max_ms;
    size_t max_chunk;   /* 0: whatever is there */
    int random_chunks;
} schedule_t;

static const schedule_t default_schedule = {0u, 1u, 4u, 0u, 1};
static schedule_t current_schedule; /* of the last hal_start: frame times are checked against it */

static void hal_start(const schedule_t *schedule)
{
    current_schedule = *schedule;
    node_host_hal_reset();
    node_host_hal.stream = stream.bytes;
    node_host_hal.stream_size = stream.size;
    node_host_hal.frames = frames;
    node_host_hal.frame_ms = frame_ms;
    node_host_hal.frame_capacity = MAX_FRAMES;
    node_host_hal.max_chunk = schedule->max_chunk;
    node_host_hal.random_chunks = schedule->random_chunks;
    node_host_hal.random_state = rnd() | 1u;
}

/* Step the node from simulated time from_ms to to_ms inclusive, making the stream's bytes
 * available as they arrive. Returns the time after the last step. */
static uint32_t run_node(node_t *node, const schedule_t *schedule, uint32_t from_ms, uint32_t to_ms)
{
    uint32_t t = from_ms;
    size_t arrived = node_host_hal.available;
    while (t <= to_ms) {
        uint32_t step;
        while (arrived < stream.size && stream.arrival_us[arrived] <= (double)t * 1000.0) {
            arrived++;
        }
        node_host_hal.available = arrived;
        node_host_hal.now_ms = schedule->base_ms + t;
        node_step(node, schedule->base_ms + t);
        step = schedule->step_min_ms;
        if (schedule->step_max_ms > schedule->step_min_ms) {
            step += rnd() % (schedule->step_max_ms - schedule->step_min_ms + 1u);
        }
        t += step;
    }
    return t;
}

static double stream_end_ms(void)
{
    return stream.size > 0 ? stream.arrival_us[stream.size - 1] / 1000.0 : 0.0;
}

static void start_node(node_t *node, uint8_t node_id, uint16_t divider)
{
    node_config config;
    node_config_initialise(&config);
    config.node_id = node_id;
    config.rate_divider = divider;
    if (node_initialise(node, &config) != SS_OK) {
        fprintf(stderr, "node_initialise failed\n");
        exit(2);
    }
}

/* ---------------------------------------------------------------- looking at frames */

static int16_t le16(const uint8_t *b)
{
    const unsigned u = (unsigned)b[0] | ((unsigned)b[1] << 8);
    return u >= 0x8000u ? (int16_t)((long)u - 0x10000L) : (int16_t)u;
}

static int frame_kind(const ss_can_frame *f)
{
    if (f->id < 0x100u || f->id > 0x1FFu) {
        return -1;
    }
    return (int)((f->id - 0x100u) >> 6);
}

/* Indices into frames[] of the frames of one kind, in order. */
static size_t select_kind(int kind, size_t *out, size_t capacity)
{
    size_t i, n = 0;
    for (i = 0; i < node_host_hal.frame_count && n < capacity; ++i) {
        if (frame_kind(&frames[i]) == kind) {
            out[n++] = i;
        }
    }
    return n;
}

/* Packets of one WT901 type that the node could see (not corrupted), in order. */
static size_t select_packets(uint8_t type, size_t *out, size_t capacity)
{
    size_t i, n = 0;
    for (i = 0; i < stream.count && n < capacity; ++i) {
        if (stream.packets[i].type == type && !stream.packets[i].corrupt) {
            out[n++] = i;
        }
    }
    return n;
}

static size_t sel_frames[MAX_FRAMES];
static size_t sel_packets[MAX_PACKETS];

static int same_frame(const ss_can_frame *a, const ss_can_frame *b)
{
    return a->id == b->id && a->dlc == b->dlc && memcmp(a->data, b->data, sizeof a->data) == 0;
}

/* Frame f carries packet p's words (3, or 4 for a quaternion) exactly, decoded two ways. */
static int frame_carries(const ss_can_frame *f, const packet_record *p, int words)
{
    ss_can_message m;
    int k;
    if (f->dlc != 8 || ss_can_unpack(f, &m) != SS_OK) {
        return 0;
    }
    for (k = 0; k < words; ++k) {
        if (le16(f->data + 2 * k) != p->word[k] || m.raw[k] != p->word[k]) {
            return 0;
        }
    }
    return 1;
}

/* Frames of `kind` (id base + node) are exactly the packets of `type` with indices
 * 0, divider, 2 divider, ..., consecutive counters from 0 (wrapping), status as expected. */
static void check_stream_of_kind(int kind, uint8_t type, uint8_t node_id, size_t divider, uint8_t status)
{
    const size_t nf = select_kind(kind, sel_frames, MAX_FRAMES);
    const size_t np = select_packets(type, sel_packets, MAX_PACKETS);
    const size_t expected = divider == 0 ? 0 : (np + divider - 1) / divider;
    const int words = kind == SS_CAN_QUATERNION ? 4 : 3;
    size_t i;
    CHECK(nf == expected, "kind %d: %zu frames for %zu packets (divider %zu), expected %zu", kind, nf, np,
          divider, expected);
    for (i = 0; i < nf && i < expected; ++i) {
        const ss_can_frame *f = &frames[sel_frames[i]];
        const packet_record *p = &stream.packets[sel_packets[i * divider]];
        CHECK_OR_BREAK(f->id == 0x100u + 0x40u * (unsigned)kind + node_id, "kind %d frame %zu: id 0x%X", kind, i,
                       (unsigned)f->id);
        CHECK_OR_BREAK(f->dlc == 8, "kind %d frame %zu: DLC %u", kind, i, f->dlc);
        CHECK_OR_BREAK(frame_carries(f, p, words), "kind %d frame %zu: words differ from packet %zu", kind, i,
                       sel_packets[i * divider]);
        if (kind != SS_CAN_QUATERNION) {
            CHECK_OR_BREAK(f->data[6] == (uint8_t)(i & 0xFFu), "kind %d frame %zu: counter %u", kind, i, f->data[6]);
            CHECK_OR_BREAK(f->data[7] == status, "kind %d frame %zu: status 0x%02X", kind, i, f->data[7]);
        }
        /* never before the packet was complete, and at the first step after it */
        {
            const double done_ms = stream.arrival_us[p->end - 1] / 1000.0;
            const double sent_ms = (double)(uint32_t)(frame_ms[sel_frames[i]] - current_schedule.base_ms);
            CHECK_OR_BREAK(sent_ms >= done_ms && sent_ms < done_ms + (double)current_schedule.step_max_ms,
                           "kind %d frame %zu: sent at %.3f ms, packet complete at %.3f ms", kind, i, sent_ms,
                           done_ms);
        }
    }
}

/* ---------------------------------------------------------------- the tests */

static void test_config_defaults_and_errors(void)
{
    node_config config;
    node_t node;
    node_config_initialise(&config);
    CHECK(config.node_id == 0u, "default node id %u", config.node_id);
    CHECK(config.sensor_timeout_ms == 100u, "default timeout %u", (unsigned)config.sensor_timeout_ms);
    CHECK(config.timeout_period_ms == 100u, "default timeout period %u", (unsigned)config.timeout_period_ms);
    CHECK(config.rate_divider == 10u, "default divider %u", config.rate_divider);
    CHECK(node_initialise(&node, &config) == SS_OK, "defaults rejected");

    config.node_id = 63;
    CHECK(node_initialise(&node, &config) == SS_OK, "node 63 rejected");
    config.node_id = 64;
    CHECK(node_initialise(&node, &config) == SS_ERROR_ARGUMENT, "node 64 accepted");
    CHECK(node.config.node_id == 0u && node.config.sensor_timeout_ms == 100u, "rejected config not replaced by defaults");
    node_config_initialise(&config);
    config.sensor_timeout_ms = 0;
    CHECK(node_initialise(&node, &config) == SS_ERROR_ARGUMENT, "timeout 0 accepted");
    node_config_initialise(&config);
    config.timeout_period_ms = 0;
    CHECK(node_initialise(&node, &config) == SS_ERROR_ARGUMENT, "period 0 accepted");
    CHECK(node_initialise(&node, NULL) == SS_ERROR_ARGUMENT, "NULL config accepted");
    CHECK(node_initialise(NULL, &config) == SS_ERROR_ARGUMENT, "NULL node accepted");
    node_step(NULL, 0);           /* must not crash */
    node_feed(NULL, NULL, 5, 0);  /* must not crash */
    node_config_initialise(NULL); /* must not crash */
}

/* 600 samples (counters wrap twice), random words incl. the extremes, random chunks and steps. */
static void test_frames_match_packets(void)
{
    node_t node;
    stream_reset();
    put_cycles(0, 600);
    start_node(&node, 37, 10);
    hal_start(&default_schedule);
    run_node(&node, &default_schedule, 0, (uint32_t)stream_end_ms() + 10u);
    CHECK(node_host_hal.position == stream.size, "node read %zu of %zu bytes", node_host_hal.position, stream.size);
    CHECK(node_host_hal.frame_count == 600 + 600 + 60 + 60, "%zu frames", node_host_hal.frame_count);
    check_stream_of_kind(SS_CAN_EULER, SS_WT901_ANGLE, 37, 1, 0u);
    check_stream_of_kind(SS_CAN_QUATERNION, SS_WT901_QUATERNION, 37, 1, 0u);
    check_stream_of_kind(SS_CAN_GYRO, SS_WT901_GYRO, 37, 10, 0u);
    check_stream_of_kind(SS_CAN_ACCEL, SS_WT901_ACCEL, 37, 10, 0u);
    CHECK(node.counters.frames_sent[SS_CAN_EULER] == 600u, "frames_sent euler %u",
          (unsigned)node.counters.frames_sent[SS_CAN_EULER]);
    CHECK(node.counters.timeouts == 0u && node.counters.timeout_frames == 0u, "timeouts in a steady stream");
    CHECK(node.parser.packets == 2400u && node.parser.checksum_errors == 0u && node.parser.bytes_skipped == 0u,
          "parser counters %u %u %u", (unsigned)node.parser.packets, (unsigned)node.parser.checksum_errors,
          (unsigned)node.parser.bytes_skipped);
    CHECK(node.counters.bytes_read == stream.size, "bytes_read %u", (unsigned)node.counters.bytes_read);
}

/* The same stream in one piece, one byte a read, and random chunks: the same frames. */
static void test_chunking_does_not_matter(void)
{
    static ss_can_frame reference[MAX_FRAMES];
    size_t reference_count, i;
    node_t node;
    schedule_t one_byte = {0u, 1u, 1u, 1u, 0};
    schedule_t random = {0u, 1u, 7u, 13u, 1};
    stream_reset();
    put_cycles(0, 120);

    start_node(&node, 5, 3);
    hal_start(&default_schedule);
    node_feed(&node, stream.bytes, stream.size, 1234u);
    reference_count = node_host_hal.frame_count;
    memcpy(reference, frames, reference_count * sizeof frames[0]);
    CHECK(reference_count == 120 + 120 + 40 + 40, "node_feed: %zu frames", reference_count);

    /* one byte per read: a step reads at most NODE_STEP_MAX_BYTES, so give it steps enough */
    start_node(&node, 5, 3);
    hal_start(&one_byte);
    run_node(&node, &one_byte, 0, (uint32_t)stream_end_ms() + 50u);
    CHECK(node_host_hal.reads == stream.size, "one-byte reads: %zu for %zu bytes", node_host_hal.reads, stream.size);
    CHECK(node_host_hal.frame_count == reference_count, "one-byte reads: %zu frames", node_host_hal.frame_count);
    for (i = 0; i < reference_count && i < node_host_hal.frame_count; ++i) {
        CHECK_OR_BREAK(same_frame(&frames[i], &reference[i]), "one-byte reads: frame %zu differs", i);
    }

    start_node(&node, 5, 3);
    hal_start(&random);
    run_node(&node, &random, 0, (uint32_t)stream_end_ms() + 50u);
    CHECK(node_host_hal.frame_count == reference_count, "random chunks: %zu frames", node_host_hal.frame_count);
    for (i = 0; i < reference_count && i < node_host_hal.frame_count; ++i) {
        CHECK_OR_BREAK(same_frame(&frames[i], &reference[i]), "random chunks: frame %zu differs", i);
    }
    check_stream_of_kind(SS_CAN_EULER, SS_WT901_ANGLE, 5, 1, 0u);
    check_stream_of_kind(SS_CAN_GYRO, SS_WT901_GYRO, 5, 3, 0u);
    check_stream_of_kind(SS_CAN_ACCEL, SS_WT901_ACCEL, 5, 3, 0u);
}

static void test_rate_divider(void)
{
    static const uint16_t dividers[] = {1, 2, 7, 10, 250, 0};
    size_t d;
    stream_reset();
    put_cycles(0, 300);
    for (d = 0; d < sizeof dividers / sizeof dividers[0]; ++d) {
        node_t node;
        start_node(&node, 12, dividers[d]);
        hal_start(&default_schedule);
        run_node(&node, &default_schedule, 0, (uint32_t)stream_end_ms() + 10u);
        check_stream_of_kind(SS_CAN_EULER, SS_WT901_ANGLE, 12, 1, 0u);
        check_stream_of_kind(SS_CAN_GYRO, SS_WT901_GYRO, 12, dividers[d], 0u);
        check_stream_of_kind(SS_CAN_ACCEL, SS_WT901_ACCEL, 12, dividers[d], 0u);
    }
}

static void test_node_ids(void)
{
    static const uint8_t ids[] = {0, 1, 63};
    size_t i;
    stream_reset();
    put_cycles(0, 20);
    for (i = 0; i < sizeof ids / sizeof ids[0]; ++i) {
        node_t node;
        start_node(&node, ids[i], 1);
        hal_start(&default_schedule);
        run_node(&node, &default_schedule, 0, (uint32_t)stream_end_ms() + 10u);
        check_stream_of_kind(SS_CAN_EULER, SS_WT901_ANGLE, ids[i], 1, 0u);
        check_stream_of_kind(SS_CAN_QUATERNION, SS_WT901_QUATERNION, ids[i], 1, 0u);
        check_stream_of_kind(SS_CAN_GYRO, SS_WT901_GYRO, ids[i], 1, 0u);
        check_stream_of_kind(SS_CAN_ACCEL, SS_WT901_ACCEL, ids[i], 1, 0u);
    }
    CHECK(frames[0].id == 0x1C0u + 63u, "first frame of node 63: id 0x%X", (unsigned)frames[0].id);
}

/* Silence: 50 cycles, 1 s without a byte, 50 cycles. Steps every millisecond. Timeout frames
 * start once more than 100 ms passed since the last good packet, come every 100 ms, carry zero
 * angles, the last sample's counter and SENSOR_TIMEOUT; when packets resume the Euler frames
 * continue with the next counter and no timeout bit. base_ms puts the silence across the
 * wrap of the millisecond clock. Returns the number of timeout frames. */
static size_t check_silence(uint32_t base_ms)
{
    const schedule_t every_ms = {base_ms, 1u, 1u, 0u, 1};
    node_t node;
    size_t i, n, timeout_frames = 0, euler_after = 0;
    uint32_t last_good_ms, resume_ms, expected_next;
    stream_reset();
    put_cycles(0, 50);
    last_good_ms = (uint32_t)(stream.arrival_us[stream.size - 1] / 1000.0) + 1u; /* the step that read it */
    put_cycles(150, 50);                                                             /* at 1.5 s */
    resume_ms = (uint32_t)(stream.arrival_us[stream.packets[200].end - 1] / 1000.0) + 1u;

    start_node(&node, 9, 10);
    hal_start(&every_ms);
    run_node(&node, &every_ms, 0, (uint32_t)stream_end_ms() + 5u);

    n = select_kind(SS_CAN_EULER, sel_frames, MAX_FRAMES);
    expected_next = last_good_ms + 101u;
    for (i = 0; i < n; ++i) {
        const ss_can_frame *f = &frames[sel_frames[i]];
        const uint32_t t = frame_ms[sel_frames[i]] - base_ms;
        if ((f->data[7] & SS_CAN_STATUS_SENSOR_TIMEOUT) != 0u) {
            CHECK_OR_BREAK(t > last_good_ms + 100u && t < resume_ms, "timeout frame at %u ms (last packet %u, resume %u)",
                           (unsigned)t, (unsigned)last_good_ms, (unsigned)resume_ms);
            CHECK_OR_BREAK(t == expected_next, "timeout frame at %u ms, expected %u", (unsigned)t,
                           (unsigned)expected_next);
            CHECK_OR_BREAK(le16(f->data) == 0 && le16(f->data + 2) == 0 && le16(f->data + 4) == 0,
                           "timeout frame with angles");
            CHECK_OR_BREAK(f->data[6] == 49u, "timeout frame counter %u, expected 49", f->data[6]);
            CHECK_OR_BREAK(f->data[7] == SS_CAN_STATUS_SENSOR_TIMEOUT, "timeout frame status 0x%02X", f->data[7]);
            CHECK_OR_BREAK(f->id == 0x100u + 9u, "timeout frame id 0x%X", (unsigned)f->id);
            expected_next += 100u;
            timeout_frames++;
        } else if (t >= resume_ms) {
            CHECK_OR_BREAK(f->data[6] == (uint8_t)(50u + euler_after), "Euler frame after silence: counter %u",
                           f->data[6]);
            CHECK_OR_BREAK(f->data[7] == 0u, "Euler frame after silence: status 0x%02X", f->data[7]);
            euler_after++;
        }
    }
    /* last good packet at L, silence until R: frames at L+101, L+201, ... < R */
    {
        size_t expected = 0;
        uint32_t t;
        for (t = last_good_ms + 101u; t < resume_ms; t += 100u) {
            expected++;
        }
        CHECK(timeout_frames == expected && expected >= 9u, "%zu timeout frames, expected %zu", timeout_frames, expected);
    }
    CHECK(euler_after == 50u, "%zu Euler frames after the silence", euler_after);
    CHECK(node.counters.timeouts == 1u, "timeouts %u", (unsigned)node.counters.timeouts);
    CHECK(node.counters.timeout_frames == timeout_frames, "timeout_frames %u", (unsigned)node.counters.timeout_frames);
    CHECK(n == 100u + timeout_frames, "%zu Euler frames in all", n);
    /* the other kinds are untouched by the silence */
    check_stream_of_kind(SS_CAN_QUATERNION, SS_WT901_QUATERNION, 9, 1, 0u);
    return timeout_frames;
}

static void test_silence_reports_timeout(void)
{
    const size_t plain = check_silence(0u);
    const size_t wrapped = check_silence(0xFFFFFFFFu - 700u); /* the silence spans now_ms wrapping to 0 */
    CHECK(plain == wrapped, "%zu timeout frames, %zu across the clock wrap", plain, wrapped);
}

/* A node whose sensor never speaks: timeout frames from timeout on, counter 255 (the one
 * before the first sample's 0); the first real sample is counter 0, no timeout bit. Steps
 * sparser than the period give one frame per step, never a burst. */
static void test_silent_from_boot(void)
{
    node_t node;
    node_config config;
    const schedule_t every_ms = {1000u, 1u, 1u, 0u, 1};
    const schedule_t sparse = {1000u, 250u, 250u, 0u, 1};
    size_t n, i;
    stream_reset();
    node_config_initialise(&config);
    config.node_id = 3;
    config.sensor_timeout_ms = 50u;
    config.timeout_period_ms = 200u;
    node_initialise(&node, &config);
    hal_start(&every_ms);
    run_node(&node, &every_ms, 0, 1000);
    n = select_kind(SS_CAN_EULER, sel_frames, MAX_FRAMES);
    CHECK(node_host_hal.frame_count == n, "non-Euler frames while silent");
    CHECK(n == 5u, "%zu timeout frames in 1 s (timeout 50 ms, period 200 ms)", n);
    for (i = 0; i < n; ++i) {
        const ss_can_frame *f = &frames[sel_frames[i]];
        CHECK_OR_BREAK(frame_ms[sel_frames[i]] == 1000u + 51u + 200u * i, "timeout frame %zu at %u", i,
                       (unsigned)frame_ms[sel_frames[i]]);
        CHECK_OR_BREAK(f->data[6] == 255u && f->data[7] == SS_CAN_STATUS_SENSOR_TIMEOUT, "frame %zu counter %u status %u",
                       i, f->data[6], f->data[7]);
    }

    node_initialise(&node, &config);
    hal_start(&sparse);
    run_node(&node, &sparse, 0, 2000);
    CHECK(node_host_hal.frame_count == 8u, "%zu timeout frames for 9 steps 250 ms apart", node_host_hal.frame_count);

    /* then the sensor starts */
    stream_reset();
    put_cycles(201, 10); /* from 2.01 s of simulated time */
    node_host_hal.stream = stream.bytes;
    node_host_hal.stream_size = stream.size;
    node_host_hal.available = 0;
    node_host_hal.position = 0;
    node_host_hal.frame_count = 0;
    run_node(&node, &every_ms, 2001, (uint32_t)stream_end_ms() + 5u);
    n = select_kind(SS_CAN_EULER, sel_frames, MAX_FRAMES);
    CHECK(n == 10u, "%zu Euler frames once the sensor speaks", n);
    CHECK(n > 0 && frames[sel_frames[0]].data[6] == 0u && frames[sel_frames[0]].data[7] == 0u,
          "first sample: counter %u status %u", frames[sel_frames[0]].data[6], frames[sel_frames[0]].data[7]);
}

/* Good packets of types the node does not forward (time, magnetic field, an unknown type)
 * still show that the sensor is alive: no timeout frames, no other frames. */
static void test_other_packets_keep_node_alive(void)
{
    const schedule_t every_ms = {0u, 1u, 1u, 0u, 1};
    node_t node;
    size_t c;
    stream_reset();
    for (c = 0; c < 60; ++c) {
        idle_until((double)c * 10000.0);
        put_packet(SS_WT901_TIME, NULL, 0);
        put_packet(SS_WT901_MAG, NULL, 0);
        put_packet(0x5A, NULL, 0);
    }
    start_node(&node, 1, 1);
    hal_start(&every_ms);
    run_node(&node, &every_ms, 0, (uint32_t)stream_end_ms() + 100u); /* ends before the timeout */
    CHECK(node_host_hal.frame_count == 0u, "%zu frames from time/magnetic/unknown packets", node_host_hal.frame_count);
    CHECK(node.parser.packets == 180u && node.parser.unknown_types == 60u, "parser: %u packets, %u unknown",
          (unsigned)node.parser.packets, (unsigned)node.parser.unknown_types);
    run_node(&node, &every_ms, (uint32_t)stream_end_ms() + 101u, (uint32_t)stream_end_ms() + 130u);
    CHECK(node_host_hal.frame_count == 1u && node.counters.timeout_frames == 1u,
          "no timeout frame once they stop (%zu frames)", node_host_hal.frame_count);
}

/* The frames of `kind`: `count` of them, counters 0, 1, 2, ... (unless check_counters is 0),
 * status `bits` on frame `flagged` only (none flagged when flagged >= count), 0 on the others. */
static void expect_status(int kind, size_t count, size_t flagged, uint8_t bits, int check_counters)
{
    const size_t n = select_kind(kind, sel_frames, MAX_FRAMES);
    size_t i;
    CHECK(n == count, "kind %d: %zu frames, expected %zu", kind, n, count);
    for (i = 0; i < n; ++i) {
        const ss_can_frame *f = &frames[sel_frames[i]];
        const uint8_t expected = i == flagged ? bits : 0u;
        CHECK_OR_BREAK(f->data[7] == expected, "kind %d frame %zu: status 0x%02X, expected 0x%02X", kind, i, f->data[7],
                       expected);
        CHECK_OR_BREAK(!check_counters || f->data[6] == (uint8_t)i, "kind %d frame %zu: counter %u", kind, i,
                       f->data[6]);
    }
}

#define NONE ((size_t)-1)
#define CHECKSUM_BITS (SS_CAN_STATUS_CHECKSUM_ERRORS | SS_CAN_STATUS_RESYNC)

/* A corrupted checksum: that packet is lost (no frame, no counter step: the counter counts the
 * samples the node received); the next frame with a status byte (Euler, rate or acceleration)
 * carries CHECKSUM_ERRORS, and RESYNC since the parser skipped the bad candidate's bytes; every
 * other frame is clean. */
static void test_checksum_error_flags_next_frame_once(void)
{
    node_t node;
    size_t np;
    stream_reset();
    put_cycles(0, 20);
    put_cycle(200000.0, SS_WT901_ANGLE); /* cycle 20: its angle packet corrupted */
    put_cycles(21, 19);
    start_node(&node, 7, 10);
    hal_start(&default_schedule);
    run_node(&node, &default_schedule, 0, (uint32_t)stream_end_ms() + 10u);
    CHECK(node.parser.checksum_errors == 1u, "parser saw %u checksum errors", (unsigned)node.parser.checksum_errors);
    /* next: cycle 20's quaternion (no status), cycle 21's acceleration and rate (divided away),
     * cycle 21's angle: Euler frame 20 */
    expect_status(SS_CAN_EULER, 39, 20, CHECKSUM_BITS, 1);
    expect_status(SS_CAN_GYRO, 4, NONE, 0, 1);
    expect_status(SS_CAN_ACCEL, 4, NONE, 0, 1);
    check_stream_of_kind(SS_CAN_QUATERNION, SS_WT901_QUATERNION, 7, 1, 0u);
    np = select_packets(SS_WT901_ANGLE, sel_packets, MAX_PACKETS);
    CHECK(np == 39u && select_kind(SS_CAN_EULER, sel_frames, MAX_FRAMES) == 39u &&
              frame_carries(&frames[sel_frames[20]], &stream.packets[sel_packets[20]], 3),
          "Euler frame 20 does not carry cycle 21's angles");

    /* the quaternion of cycle 10 corrupted, every rate/acceleration packet sent: the bit goes
     * on cycle 11's acceleration frame, not on the Euler frames */
    stream_reset();
    put_cycles(0, 10);
    put_cycle(100000.0, SS_WT901_QUATERNION);
    put_cycles(11, 9);
    start_node(&node, 7, 1);
    hal_start(&default_schedule);
    run_node(&node, &default_schedule, 0, (uint32_t)stream_end_ms() + 10u);
    expect_status(SS_CAN_ACCEL, 20, 11, CHECKSUM_BITS, 1);
    expect_status(SS_CAN_EULER, 20, NONE, 0, 1);
    expect_status(SS_CAN_GYRO, 20, NONE, 0, 1);
    CHECK(select_kind(SS_CAN_QUATERNION, sel_frames, MAX_FRAMES) == 19u, "quaternion frames");
}

/* Garbage between packets (no 0x55 in it) and a stream that starts in the middle of a packet:
 * RESYNC (never CHECKSUM_ERRORS) once, on the next frame with a status byte; every packet
 * after the garbage delivered. */
static void test_garbage_sets_resync_once(void)
{
    static uint8_t shifted[MAX_BYTES];
    node_t node;
    size_t cut = 5;
    stream_reset();
    put_cycles(0, 10);
    put_garbage(7);
    put_cycles(10, 20);
    start_node(&node, 2, 1);
    hal_start(&default_schedule);
    run_node(&node, &default_schedule, 0, (uint32_t)stream_end_ms() + 10u);
    CHECK(node.parser.bytes_skipped == 7u && node.parser.checksum_errors == 0u, "parser skipped %u, %u checksum errors",
          (unsigned)node.parser.bytes_skipped, (unsigned)node.parser.checksum_errors);
    expect_status(SS_CAN_ACCEL, 30, 10, SS_CAN_STATUS_RESYNC, 1); /* cycle 10's acceleration follows the garbage */
    expect_status(SS_CAN_GYRO, 30, NONE, 0, 1);
    expect_status(SS_CAN_EULER, 30, NONE, 0, 1);

    /* join the line in the middle of the first packet (a cut whose tail holds no 0x55, so the
     * parser skips it whole): cycle 0's acceleration is lost, its rate frame carries RESYNC */
    while (cut < SS_WT901_PACKET_SIZE &&
           memchr(stream.bytes + cut, SS_WT901_HEADER, SS_WT901_PACKET_SIZE - cut) != NULL) {
        cut++;
    }
    memcpy(shifted, stream.bytes + cut, stream.size - cut);
    start_node(&node, 2, 1);
    hal_start(&default_schedule);
    node_feed(&node, shifted, stream.size - cut, 0u);
    CHECK(node.parser.bytes_skipped == (uint32_t)(SS_WT901_PACKET_SIZE - cut) + 7u, "skipped %u after a cut of %zu",
          (unsigned)node.parser.bytes_skipped, cut);
    expect_status(SS_CAN_GYRO, 30, 0, SS_CAN_STATUS_RESYNC, 1);
    expect_status(SS_CAN_ACCEL, 29, 9, SS_CAN_STATUS_RESYNC, 1);
    expect_status(SS_CAN_EULER, 30, NONE, 0, 1);
}

/* Bytes that make no good packet do not end a silence, and the timeout frames carry what
 * the parser saw: RESYNC on the first timeout frame after the garbage, then not again. */
static void test_garbage_during_silence(void)
{
    const schedule_t every_ms = {0u, 1u, 1u, 0u, 1};
    node_t node;
    size_t n, i, flagged = 0, first_flagged = NONE;
    double garbage_ms;
    stream_reset();
    put_cycles(0, 10);
    idle_until(300000.0);
    put_garbage(30);
    garbage_ms = stream_end_ms();
    start_node(&node, 6, 10);
    hal_start(&every_ms);
    run_node(&node, &every_ms, 0, 800);
    n = select_kind(SS_CAN_EULER, sel_frames, MAX_FRAMES);
    for (i = 10; i < n; ++i) {
        const ss_can_frame *f = &frames[sel_frames[i]];
        CHECK_OR_BREAK((f->data[7] & SS_CAN_STATUS_SENSOR_TIMEOUT) != 0u, "frame %zu after the packets: status 0x%02X",
                       i, f->data[7]);
        if ((f->data[7] & SS_CAN_STATUS_RESYNC) != 0u) {
            flagged++;
            first_flagged = first_flagged == NONE ? i : first_flagged;
        }
    }
    CHECK(n == 10u + 7u, "%zu Euler frames: 10 samples and timeout frames at ~195, 295, ..., 795 ms", n);
    CHECK(flagged == 1u && first_flagged < n && (double)frame_ms[sel_frames[first_flagged]] >= garbage_ms &&
              (double)frame_ms[sel_frames[first_flagged - 1]] < garbage_ms,
          "RESYNC on %zu timeout frames (first %zu), garbage ends at %.1f ms", flagged, first_flagged, garbage_ms);
    CHECK(node.counters.timeouts == 1u, "%u timeouts", (unsigned)node.counters.timeouts);
}

/* ---- CAN TX failures */

typedef struct {
    size_t window_from, window_to; /* refuse attempts in [from, to): a full TX queue */
    size_t every;                  /* and every `every`-th attempt */
} refusal_t;

static int refuse(void *context, size_t attempt, const ss_can_frame *frame)
{
    const refusal_t *r = (const refusal_t *)context;
    (void)frame;
    if (attempt >= r->window_from && attempt < r->window_to) {
        return 0;
    }
    return r->every == 0 || attempt % r->every != r->every - 1;
}

/* A TX queue that refuses frames: each refused frame is counted as a drop of its kind, the
 * counters advance anyway, so the gaps in the delivered counters add up to the drops, and
 * every delivered frame still carries the packet its counter says. */
static void test_tx_failures_counted(void)
{
    refusal_t refusal = {100, 140, 17};
    node_t node;
    uint32_t total_dropped = 0;
    int kind;
    stream_reset();
    put_cycles(0, 400);
    start_node(&node, 20, 4);
    hal_start(&default_schedule);
    node_host_hal.tx_accept = refuse;
    node_host_hal.tx_context = &refusal;
    run_node(&node, &default_schedule, 0, (uint32_t)stream_end_ms() + 10u);

    for (kind = 0; kind < NODE_KINDS; ++kind) {
        total_dropped += node.counters.frames_dropped[kind];
        CHECK(node.counters.frames_sent[kind] == select_kind(kind, sel_frames, MAX_FRAMES),
              "kind %d: frames_sent %u, delivered %zu", kind, (unsigned)node.counters.frames_sent[kind],
              select_kind(kind, sel_frames, MAX_FRAMES));
    }
    CHECK(total_dropped == node_host_hal.tx_refused && total_dropped > 40u, "dropped %u, refused %zu",
          (unsigned)total_dropped, node_host_hal.tx_refused);
    CHECK(node_host_hal.tx_attempts == 400u + 400u + 100u + 100u, "%zu send attempts", node_host_hal.tx_attempts);

    {
        static const struct { int kind; uint8_t type; size_t divider; } kinds[] = {
            {SS_CAN_EULER, SS_WT901_ANGLE, 1}, {SS_CAN_GYRO, SS_WT901_GYRO, 4}, {SS_CAN_ACCEL, SS_WT901_ACCEL, 4}};
        size_t k;
        for (k = 0; k < 3; ++k) {
            const size_t n = select_kind(kinds[k].kind, sel_frames, MAX_FRAMES);
            const size_t np = select_packets(kinds[k].type, sel_packets, MAX_PACKETS);
            size_t i, index = 0, gaps = 0;
            for (i = 0; i < n; ++i) {
                const ss_can_frame *f = &frames[sel_frames[i]];
                if (i == 0) {
                    index = f->data[6]; /* first delivered: its counter is its sample index (< 256) */
                } else {
                    const size_t step = (size_t)(uint8_t)(f->data[6] - frames[sel_frames[i - 1]].data[6]);
                    CHECK_OR_BREAK(step >= 1, "kind %d: counter repeats at frame %zu", kinds[k].kind, i);
                    gaps += step - 1;
                    index += step;
                }
                CHECK_OR_BREAK(index * kinds[k].divider < np &&
                                   frame_carries(f, &stream.packets[sel_packets[index * kinds[k].divider]], 3),
                               "kind %d: delivered frame %zu (sample %zu) carries the wrong words", kinds[k].kind, i,
                               index);
            }
            gaps += n > 0 ? frames[sel_frames[0]].data[6] : 0; /* drops before the first delivered frame */
            /* drops after the last delivered frame */
            gaps += (np + kinds[k].divider - 1) / kinds[k].divider - 1 - index;
            CHECK(gaps == node.counters.frames_dropped[kinds[k].kind], "kind %d: counter gaps %zu, dropped %u",
                  kinds[k].kind, gaps, (unsigned)node.counters.frames_dropped[kinds[k].kind]);
        }
    }
}

/* A status bit is delivered once: if the frame that should carry it is refused, the next
 * accepted frame with a status byte carries it. */
static int refuse_eleventh_rate_frame(void *context, size_t attempt, const ss_can_frame *frame)
{
    size_t *rate_seen = (size_t *)context;
    (void)attempt;
    if (frame->id >= 0x180u && frame->id < 0x1C0u) {
        return (*rate_seen)++ != 10;
    }
    return 1;
}

static void test_status_survives_refused_frame(void)
{
    node_t node;
    size_t rate_seen = 0, n, i;
    stream_reset();
    put_cycles(0, 10);
    put_cycle(100000.0, SS_WT901_ACCEL); /* cycle 10: acceleration packet corrupted */
    put_cycles(11, 9);
    start_node(&node, 4, 1);
    hal_start(&default_schedule);
    node_host_hal.tx_accept = refuse_eleventh_rate_frame;
    node_host_hal.tx_context = &rate_seen;
    run_node(&node, &default_schedule, 0, (uint32_t)stream_end_ms() + 10u);
    /* cycle 10's rate frame (the one to carry the bit) was refused: cycle 10's Euler frame has it */
    expect_status(SS_CAN_EULER, 20, 10, CHECKSUM_BITS, 1);
    expect_status(SS_CAN_ACCEL, 19, NONE, 0, 1);
    expect_status(SS_CAN_GYRO, 19, NONE, 0, 0);
    n = select_kind(SS_CAN_GYRO, sel_frames, MAX_FRAMES);
    for (i = 0; i < n; ++i) {
        const uint8_t counter = (uint8_t)(i < 10 ? i : i + 1); /* counter 10 was refused */
        CHECK_OR_BREAK(frames[sel_frames[i]].data[6] == counter, "rate frame %zu: counter %u, expected %u", i,
                       frames[sel_frames[i]].data[6], counter);
    }
    CHECK(node.counters.frames_dropped[SS_CAN_GYRO] == 1u && node.counters.frames_sent[SS_CAN_GYRO] == 19u,
          "rate frames: %u dropped, %u sent", (unsigned)node.counters.frames_dropped[SS_CAN_GYRO],
          (unsigned)node.counters.frames_sent[SS_CAN_GYRO]);
}

/* One node_step reads at most NODE_STEP_MAX_BYTES however much is waiting. */
static void test_step_is_bounded(void)
{
    const schedule_t all = {0u, 1u, 1u, 0u, 0};
    node_t node;
    stream_reset();
    put_cycles(0, 100);
    start_node(&node, 0, 10);
    hal_start(&all);
    node_host_hal.available = stream.size;
    node_step(&node, 0);
    CHECK(node_host_hal.position == NODE_STEP_MAX_BYTES, "one step read %zu bytes", node_host_hal.position);
    node_step(&node, 1);
    CHECK(node_host_hal.position == 2 * NODE_STEP_MAX_BYTES, "two steps read %zu bytes", node_host_hal.position);
}

/* ---- recorded captures: testdata/wt901 (raw WT901 bytes + the good packets they hold,
 * written by testdata/wt901/generate.py from the protocol, not by snakesense's C code) */

/* Load NAME.bin and NAME.csv into `stream`: every byte arrives at the time (t_s) of the good
 * packet it belongs to or precedes, so garbage comes with the packet after it. */
static int load_capture(const char *name)
{
    char path[512], line[512];
    FILE *file;
    size_t i, p;
    stream_reset();
    snprintf(path, sizeof path, "%s/wt901/%s.bin", SS_TESTDATA_DIR, name);
    file = fopen(path, "rb");
    if (file == NULL) {
        fail_at(__LINE__, "cannot open %s", path);
        return 0;
    }
    stream.size = fread(stream.bytes, 1, MAX_BYTES, file);
    fclose(file);
    snprintf(path, sizeof path, "%s/wt901/%s.csv", SS_TESTDATA_DIR, name);
    file = fopen(path, "r");
    if (file == NULL || fgets(line, sizeof line, file) == NULL) {
        fail_at(__LINE__, "cannot read %s", path);
        if (file != NULL) {
            fclose(file);
        }
        return 0;
    }
    while (fgets(line, sizeof line, file) != NULL && stream.count < MAX_PACKETS) {
        double t_s;
        size_t offset;
        unsigned type;
        int w[4];
        packet_record *r = &stream.packets[stream.count];
        if (sscanf(line, "%lf,%zu,%u,%d,%d,%d,%d", &t_s, &offset, &type, &w[0], &w[1], &w[2], &w[3]) != 7 ||
            offset + SS_WT901_PACKET_SIZE > stream.size) {
            fail_at(__LINE__, "%s: bad line %zu: %s", path, stream.count + 2, line);
            fclose(file);
            return 0;
        }
        r->type = (uint8_t)type;
        for (i = 0; i < 4; ++i) {
            r->word[i] = (int16_t)w[i];
        }
        r->end = offset + SS_WT901_PACKET_SIZE;
        r->corrupt = 0;
        /* keep the time in arrival_us of the packet's last byte for now */
        stream.arrival_us[r->end - 1] = t_s * 1e6;
        stream.count++;
    }
    fclose(file);
    /* every byte up to a packet's end arrives with that packet; trailing bytes 1 ms after the last */
    for (i = 0, p = 0; i < stream.size; ++i) {
        while (p < stream.count && stream.packets[p].end <= i) {
            p++;
        }
        stream.arrival_us[i] = p < stream.count ? stream.arrival_us[stream.packets[p].end - 1]
                                                : stream.arrival_us[stream.packets[stream.count - 1].end - 1] + 1000.0;
    }
    return stream.count > 0;
}

/* Walk the good packets in order: the frames with a status byte (every angle packet, every
 * 10th rate and acceleration packet) must carry RESYNC exactly when bytes outside good packets
 * came since the previous such frame, CHECKSUM_ERRORS only then, and never SENSOR_TIMEOUT. */
static void check_capture_status(size_t *checksum_flagged)
{
    size_t p, f = 0, phase_gyro = 0, phase_accel = 0, previous_end = 0;
    int gap = 0;
    *checksum_flagged = 0;
    for (p = 0; p < stream.count; ++p) {
        const packet_record *r = &stream.packets[p];
        int status_frame = 0;
        if (r->end - SS_WT901_PACKET_SIZE != previous_end) {
            gap = 1;
        }
        previous_end = r->end;
        if (r->type == SS_WT901_ANGLE) {
            status_frame = 1;
        } else if (r->type == SS_WT901_GYRO) {
            status_frame = phase_gyro++ % 10 == 0;
        } else if (r->type == SS_WT901_ACCEL) {
            status_frame = phase_accel++ % 10 == 0;
        }
        if (!status_frame) {
            continue;
        }
        while (f < node_host_hal.frame_count && frame_kind(&frames[f]) == SS_CAN_QUATERNION) {
            f++;
        }
        CHECK_OR_BREAK(f < node_host_hal.frame_count, "no frame for packet %zu", p);
        {
            const uint8_t status = frames[f].data[7];
            CHECK_OR_BREAK(((status & SS_CAN_STATUS_RESYNC) != 0) == gap, "packet %zu (byte %zu): status 0x%02X, gap %d",
                           p, r->end - SS_WT901_PACKET_SIZE, status, gap);
            CHECK_OR_BREAK((status & SS_CAN_STATUS_CHECKSUM_ERRORS) == 0 || gap,
                           "packet %zu: CHECKSUM_ERRORS without skipped bytes", p);
            CHECK_OR_BREAK((status & SS_CAN_STATUS_SENSOR_TIMEOUT) == 0, "packet %zu: timeout bit", p);
            *checksum_flagged += (status & SS_CAN_STATUS_CHECKSUM_ERRORS) != 0;
        }
        gap = 0;
        f++;
    }
}

static void test_recorded_captures(void)
{
    char path[512], line[512];
    FILE *list;
    int captures = 0;
    snprintf(path, sizeof path, "%s/wt901/captures.csv", SS_TESTDATA_DIR);
    list = fopen(path, "r");
    if (list == NULL || fgets(line, sizeof line, list) == NULL) {
        fail_at(__LINE__, "cannot read %s", path);
        if (list != NULL) {
            fclose(list);
        }
        return;
    }
    while (fgets(line, sizeof line, list) != NULL) {
        char name[128];
        size_t bytes;
        unsigned packets, skipped, checksum_errors, unknown;
        const schedule_t every_ms = {5000u, 1u, 1u, 0u, 1};
        node_t node;
        node_config config;
        size_t checksum_flagged;
        if (sscanf(line, "%127[^,],%zu,%u,%u,%u,%u", name, &bytes, &packets, &skipped, &checksum_errors, &unknown) != 6) {
            fail_at(__LINE__, "%s: bad line %s", path, line);
            break;
        }
        if (!load_capture(name)) {
            continue;
        }
        captures++;
        CHECK(stream.size == bytes && stream.count == packets, "%s: %zu bytes, %zu packets", name, stream.size,
              stream.count);
        node_config_initialise(&config);
        config.node_id = 11;
        config.sensor_timeout_ms = 250u; /* longer than the output period of the slowest capture (10 Hz) */
        node_initialise(&node, &config);
        hal_start(&every_ms);
        run_node(&node, &every_ms, 0, (uint32_t)(stream.arrival_us[stream.size - 1] / 1000.0) + 2u);
        CHECK(node_host_hal.position == stream.size, "%s: read %zu of %zu bytes", name, node_host_hal.position,
              stream.size);
        CHECK(node.parser.packets == packets && node.parser.bytes_skipped == skipped &&
                  node.parser.checksum_errors == checksum_errors && node.parser.unknown_types == unknown,
              "%s: parser %u packets, %u skipped, %u checksum errors, %u unknown; expected %u %u %u %u", name,
              (unsigned)node.parser.packets, (unsigned)node.parser.bytes_skipped,
              (unsigned)node.parser.checksum_errors, (unsigned)node.parser.unknown_types, packets, skipped,
              checksum_errors, unknown);
        CHECK(node.counters.timeouts == 0u, "%s: %u timeouts", name, (unsigned)node.counters.timeouts);
        /* the words exactly, counters consecutive, one frame per packet (every 10th for rate/accel);
         * status is checked below, so pass the status of frame i itself */
        {
            static const struct { int kind; uint8_t type; size_t divider; } kinds[] = {
                {SS_CAN_EULER, SS_WT901_ANGLE, 1}, {SS_CAN_QUATERNION, SS_WT901_QUATERNION, 1},
                {SS_CAN_GYRO, SS_WT901_GYRO, 10}, {SS_CAN_ACCEL, SS_WT901_ACCEL, 10}};
            size_t k;
            for (k = 0; k < 4; ++k) {
                const size_t nf = select_kind(kinds[k].kind, sel_frames, MAX_FRAMES);
                const size_t np = select_packets(kinds[k].type, sel_packets, MAX_PACKETS);
                const size_t expected = (np + kinds[k].divider - 1) / kinds[k].divider;
                size_t i;
                CHECK(nf == expected, "%s kind %d: %zu frames for %zu packets", name, kinds[k].kind, nf, np);
                for (i = 0; i < nf && i < expected; ++i) {
                    const ss_can_frame *f = &frames[sel_frames[i]];
                    const packet_record *r = &stream.packets[sel_packets[i * kinds[k].divider]];
                    CHECK_OR_BREAK(f->id == 0x100u + 0x40u * (unsigned)kinds[k].kind + 11u && f->dlc == 8,
                                   "%s: frame id 0x%X DLC %u", name, (unsigned)f->id, f->dlc);
                    CHECK_OR_BREAK(frame_carries(f, r, kinds[k].kind == SS_CAN_QUATERNION ? 4 : 3),
                                   "%s kind %d frame %zu: words differ from the packet at byte %zu", name,
                                   kinds[k].kind, i, r->end - SS_WT901_PACKET_SIZE);
                    CHECK_OR_BREAK(kinds[k].kind == SS_CAN_QUATERNION || f->data[6] == (uint8_t)i,
                                   "%s kind %d frame %zu: counter %u", name, kinds[k].kind, i, f->data[6]);
                }
            }
        }
        check_capture_status(&checksum_flagged);
        CHECK((checksum_flagged > 0) == (checksum_errors > 0), "%s: %zu frames flag checksum errors, %u errors", name,
              checksum_flagged, checksum_errors);
    }
    fclose(list);
    CHECK(captures >= 2, "%d captures tested", captures);
}

/* ---------------------------------------------------------------- main */

typedef struct {
    const char *name;
    void (*run)(void);
} test_case;

int main(void)
{
    static const test_case tests[] = {
        {"config_defaults_and_errors", test_config_defaults_and_errors},
        {"frames_match_packets", test_frames_match_packets},
        {"chunking_does_not_matter", test_chunking_does_not_matter},
        {"rate_divider", test_rate_divider},
        {"node_ids", test_node_ids},
        {"silence_reports_timeout", test_silence_reports_timeout},
        {"silent_from_boot", test_silent_from_boot},
        {"other_packets_keep_node_alive", test_other_packets_keep_node_alive},
        {"checksum_error_flags_next_frame_once", test_checksum_error_flags_next_frame_once},
        {"garbage_sets_resync_once", test_garbage_sets_resync_once},
        {"garbage_during_silence", test_garbage_during_silence},
        {"tx_failures_counted", test_tx_failures_counted},
        {"status_survives_refused_frame", test_status_survives_refused_frame},
        {"step_is_bounded", test_step_is_bounded},
        {"recorded_captures", test_recorded_captures},
    };
    int passed = 0, failed = 0;
    size_t i;
    for (i = 0; i < sizeof tests / sizeof tests[0]; ++i) {
        current_failures = 0;
        tests[i].run();
        if (current_failures == 0) {
            printf("ok   %s\n", tests[i].name);
            passed++;
        } else {
            printf("FAIL %s (%d failed checks)\n", tests[i].name, current_failures);
            failed++;
        }
    }
    printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
