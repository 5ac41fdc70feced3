/* snakesense sensor node: WT901 UART bytes in, snakesense CAN frames out. See node.h and README.md. */
#include "node.h"

#include <string.h>

void node_config_initialise(node_config *config)
{
    if (config == NULL) {
        return;
    }
    config->node_id = 0u;
    config->sensor_timeout_ms = 100u;
    config->timeout_period_ms = 100u;
    config->rate_divider = 10u;
}

ss_status node_initialise(node_t *node, const node_config *config)
{
    if (node == NULL) {
        return SS_ERROR_ARGUMENT;
    }
    memset(node, 0, sizeof *node);
    ss_wt901_parser_initialise(&node->parser);
    node_config_initialise(&node->config);
    if (config == NULL || config->node_id >= SS_CAN_MAX_NODES || config->sensor_timeout_ms == 0u ||
        config->timeout_period_ms == 0u) {
        return SS_ERROR_ARGUMENT;
    }
    node->config = *config;
    return SS_OK;
}

/* Pack and hand one frame to the HAL. Quaternion frames have no counter or status; the other
 * kinds deliver the pending status bits, which stay pending when the HAL refuses the frame. */
static void send_frame(node_t *node, ss_can_kind kind, const int16_t *raw, uint8_t counter, uint8_t extra_status)
{
    ss_can_message message;
    ss_can_frame frame;
    const int words = kind == SS_CAN_QUATERNION ? 4 : 3;
    int i;

    message.kind = kind;
    message.node = node->config.node_id;
    for (i = 0; i < 4; ++i) {
        message.raw[i] = i < words ? raw[i] : 0;
    }
    message.counter = kind == SS_CAN_QUATERNION ? 0u : counter;
    message.status = kind == SS_CAN_QUATERNION ? 0u : (uint8_t)(node->pending_status | extra_status);
    if (ss_can_pack(&message, &frame) != SS_OK) {
        return; /* unreachable: node_initialise checked the node id and the kinds are ours */
    }
    if (node_hal_can_send(&frame) == 0) {
        node->counters.frames_sent[kind]++;
        if (kind != SS_CAN_QUATERNION) {
            node->pending_status = 0u;
        }
        if ((extra_status & SS_CAN_STATUS_SENSOR_TIMEOUT) != 0u) {
            node->counters.timeout_frames++;
        }
    } else {
        node->counters.frames_dropped[kind]++;
    }
}

/* A sample of a kind with a counter: the counter advances whether or not the frame went out. */
static void send_sample(node_t *node, ss_can_kind kind, const int16_t *raw)
{
    send_frame(node, kind, raw, node->counter[kind], 0u);
    node->counter[kind]++;
}

/* Rate and acceleration: packets 0, N, 2N, ... of their kind (N = rate_divider; 0 = never). */
static void send_divided(node_t *node, ss_can_kind kind, const int16_t *raw)
{
    const uint16_t divider = node->config.rate_divider;
    if (divider == 0u) {
        return;
    }
    if (node->divider_phase[kind] == 0u) {
        send_sample(node, kind, raw);
    }
    node->divider_phase[kind]++;
    if (node->divider_phase[kind] >= divider) {
        node->divider_phase[kind] = 0u;
    }
}

/* Turn new parser checksum errors / skipped bytes into pending status bits, delivered once by
 * the next Euler, rate or acceleration frame the HAL accepts. */
static void note_parser_errors(node_t *node)
{
    uint8_t bits = 0u;
    if (node->parser.checksum_errors != node->seen_checksum_errors) {
        node->seen_checksum_errors = node->parser.checksum_errors;
        bits |= SS_CAN_STATUS_CHECKSUM_ERRORS;
    }
    if (node->parser.bytes_skipped != node->seen_bytes_skipped) {
        node->seen_bytes_skipped = node->parser.bytes_skipped;
        bits |= SS_CAN_STATUS_RESYNC;
    }
    node->pending_status |= bits;
}

static void handle_packet(node_t *node, const ss_wt901_packet *packet, uint32_t now_ms)
{
    node->last_packet_ms = now_ms; /* any good packet shows the sensor is alive */
    node->silent = 0u;
    switch (packet->type) {
    case SS_WT901_ANGLE:
        send_sample(node, SS_CAN_EULER, packet->word);
        break;
    case SS_WT901_QUATERNION:
        send_frame(node, SS_CAN_QUATERNION, packet->word, 0u, 0u);
        break;
    case SS_WT901_GYRO:
        send_divided(node, SS_CAN_GYRO, packet->word);
        break;
    case SS_WT901_ACCEL:
        send_divided(node, SS_CAN_ACCEL, packet->word);
        break;
    default: /* time, magnetic field, unknown types: not forwarded */
        break;
    }
}

static void start_clock(node_t *node, uint32_t now_ms)
{
    if (!node->started) {
        node->started = 1u;
        node->last_packet_ms = now_ms;
    }
}

static void feed_bytes(node_t *node, const uint8_t *data, size_t size, uint32_t now_ms)
{
    size_t offset = 0;
    node->counters.bytes_read += (uint32_t)size;
    while (offset < size) {
        ss_wt901_packet packet;
        int complete = 0;
        const size_t used = ss_wt901_parse(&node->parser, data + offset, size - offset, &packet, &complete);
        offset += used;
        note_parser_errors(node);
        if (complete) {
            handle_packet(node, &packet, now_ms);
        } else if (used == 0u) {
            break; /* the parser made no progress: never spin */
        }
    }
}

/* Silence: no good packet for more than sensor_timeout_ms. Then an Euler frame with zero
 * angles, the last sample's counter and SENSOR_TIMEOUT set, every timeout_period_ms. */
static void check_silence(node_t *node, uint32_t now_ms)
{
    static const int16_t zeros[3] = {0, 0, 0};
    if (!node->silent) {
        if ((uint32_t)(now_ms - node->last_packet_ms) <= node->config.sensor_timeout_ms) {
            return;
        }
        node->silent = 1u;
        node->counters.timeouts++;
        node->next_timeout_frame_ms = now_ms;
    }
    if ((uint32_t)(now_ms - node->next_timeout_frame_ms) >= 0x80000000u) {
        return; /* not due yet (wrap-safe: due when now - next is "non-negative") */
    }
    send_frame(node, SS_CAN_EULER, zeros, (uint8_t)(node->counter[SS_CAN_EULER] - 1u), SS_CAN_STATUS_SENSOR_TIMEOUT);
    node->next_timeout_frame_ms = now_ms + node->config.timeout_period_ms;
}

void node_feed(node_t *node, const uint8_t *data, size_t size, uint32_t now_ms)
{
    if (node == NULL) {
        return;
    }
    start_clock(node, now_ms);
    if (data != NULL && size > 0u) {
        feed_bytes(node, data, size, now_ms);
    }
    check_silence(node, now_ms);
}

void node_step(node_t *node, uint32_t now_ms)
{
    uint8_t buffer[32];
    size_t total = 0;
    if (node == NULL) {
        return;
    }
    start_clock(node, now_ms);
    while (total < NODE_STEP_MAX_BYTES) {
        const size_t want = NODE_STEP_MAX_BYTES - total < sizeof buffer ? NODE_STEP_MAX_BYTES - total : sizeof buffer;
        size_t got = node_hal_uart_read(buffer, want);
        if (got == 0u) {
            break;
        }
        if (got > want) {
            got = want; /* never trust a HAL that reports more than was asked for */
        }
        feed_bytes(node, buffer, got, now_ms);
        total += got;
    }
    check_silence(node, now_ms);
}
