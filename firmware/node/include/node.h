/**
 * @file node.h
 * @brief snakesense sensor node: WT901 UART bytes in, snakesense CAN frames out.
 *
 * Portable C99, no heap, no stdio. The node parses the WT901 byte stream with the core's
 * ss_wt901 parser and sends, through ss_can_pack (docs/can.md):
 *   - an Euler frame (0x100 + id) for every angle packet (0x53),
 *   - a quaternion frame (0x140 + id) for every quaternion packet (0x59),
 *   - an angular-rate frame (0x180 + id) for every rate_divider-th rate packet (0x52) and an
 *     acceleration frame (0x1C0 + id) for every rate_divider-th acceleration packet (0x51).
 * While the WT901 is silent (no good packet for sensor_timeout_ms) it sends, every
 * timeout_period_ms, an Euler frame with SS_CAN_STATUS_SENSOR_TIMEOUT set and zero angles.
 * README.md in this directory describes the frames, counters and status bits in full.
 *
 * The hardware layer is two functions the port defines (see "HAL" below); time comes in
 * as the now_ms argument of node_step, so the node needs no timer of its own.
 */
#ifndef SNAKESENSE_NODE_H
#define SNAKESENSE_NODE_H

#include <stddef.h>
#include <stdint.h>

#include "snakesense/ss_can.h"
#include "snakesense/ss_types.h"
#include "snakesense/ss_wt901.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- HAL: defined by the port (ports/arduino, ports/host, your board) ---- */

/**
 * Copy up to `max` bytes the WT901 has sent since the last call into `buf`, without waiting.
 * @return the number of bytes copied, 0 when none are waiting.
 */
size_t node_hal_uart_read(uint8_t *buf, size_t max);

/**
 * Queue one classic CAN frame (11-bit id, DLC 8) for transmission, without waiting for the bus.
 * @return 0 when the frame was queued, anything else when it was not (TX queue full, bus off).
 *         The node counts the drop and does not retry: the counter gap tells the host.
 */
int node_hal_can_send(const ss_can_frame *frame);

/* ---- configuration ---- */

/** Frame kinds the node sends, indexing node_counters' arrays (same values as ss_can_kind). */
#define NODE_KINDS 4

typedef struct {
    uint8_t node_id;            /**< CAN node id 0..63 (frames 0x100 + id, ...); default 0 */
    uint32_t sensor_timeout_ms; /**< silence longer than this is a sensor timeout; default 100, >= 1 */
    uint32_t timeout_period_ms; /**< period of the timeout status frames while silent; default 100 (10 Hz), >= 1 */
    uint16_t rate_divider;      /**< send every Nth rate packet and every Nth acceleration packet;
                                     default 10; 1 = all; 0 = never */
} node_config;

/** Fill `config` with the defaults above. */
void node_config_initialise(node_config *config);

/* ---- state ---- */

/** Health counters, free-running (wrap at 2^32). Arrays are indexed by ss_can_kind. */
typedef struct {
    uint32_t frames_sent[NODE_KINDS];    /**< frames node_hal_can_send accepted */
    uint32_t frames_dropped[NODE_KINDS]; /**< frames node_hal_can_send refused (counter advanced anyway) */
    uint32_t timeout_frames;             /**< Euler timeout status frames accepted (also in frames_sent[0]) */
    uint32_t timeouts;                   /**< times the sensor went silent */
    uint32_t bytes_read;                 /**< bytes received from the UART */
} node_counters;

/** The node's state. Caller-owned (a static or global on an MCU); fill with node_initialise. */
typedef struct {
    node_config config;
    ss_wt901_parser parser;               /**< the WT901 parser, with its own counters */
    node_counters counters;
    uint8_t counter[NODE_KINDS];          /**< next counter per kind (Euler: angle samples received) */
    uint8_t pending_status;               /**< error status bits not yet delivered */
    uint16_t divider_phase[NODE_KINDS];   /**< rate/accel packets since the last one sent */
    uint32_t seen_checksum_errors;        /**< parser counters already turned into status bits */
    uint32_t seen_bytes_skipped;
    uint32_t last_packet_ms;              /**< time of the last good packet (or of the first step) */
    uint32_t next_timeout_frame_ms;       /**< when the next timeout status frame is due */
    uint8_t started;                      /**< 1 once a time has been seen */
    uint8_t silent;                       /**< 1 while the sensor is timed out */
} node_t;

/**
 * Start a node with `config` (copied). The silence clock starts at the first node_step/node_feed.
 * @return SS_OK; SS_ERROR_ARGUMENT for a null pointer, node_id > 63 or a zero timeout or period
 *         (the node is then left initialised with the defaults and node id 0).
 */
ss_status node_initialise(node_t *node, const node_config *config);

/**
 * One pass of the main loop: read what the UART has (node_hal_uart_read, at most
 * NODE_STEP_MAX_BYTES per call), turn complete packets into frames (node_hal_can_send), then
 * check for sensor silence. Call it often (every 1..10 ms); `now_ms` is a free-running
 * millisecond clock (wraps at 2^32, e.g. Arduino's millis()).
 */
void node_step(node_t *node, uint32_t now_ms);

/**
 * The same without the UART read: for ports whose bytes arrive by DMA or interrupt into a
 * buffer of their own. Feeds `size` bytes received by `now_ms`, then checks for silence.
 */
void node_feed(node_t *node, const uint8_t *data, size_t size, uint32_t now_ms);

/** Largest number of bytes one node_step reads (bounds its time: about 22 ms of 115200 baud). */
#ifndef NODE_STEP_MAX_BYTES
#define NODE_STEP_MAX_BYTES 256u
#endif

#ifdef __cplusplus
}
#endif

#endif /* SNAKESENSE_NODE_H */
