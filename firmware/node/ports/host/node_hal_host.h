/**
 * @file node_hal_host.h
 * @brief Host (PC) implementation of the node HAL, scripted from memory: used by the tests and
 *        by node_host (a WT901 byte file in, a candump log out).
 *
 * UART: node_hal_uart_read hands out bytes of `stream` up to `available` (the test or the
 * timing simulation moves `available` forward as the bytes "arrive"), in chunks of at most
 * max_chunk bytes, random sizes 1..max_chunk when random_chunks is set.
 * CAN: node_hal_can_send asks `tx_accept` (if set) whether the TX queue takes the frame,
 * stores accepted frames in `frames` (up to frame_capacity; more are counted in
 * frames_overflow) with the `now_ms` the caller last set, and calls `on_frame` if set.
 * One global instance (the HAL is two free functions): node_host_hal.
 */
#ifndef NODE_HAL_HOST_H
#define NODE_HAL_HOST_H

#include <stddef.h>
#include <stdint.h>

#include "node.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    /* UART */
    const uint8_t *stream;
    size_t stream_size;
    size_t available;     /**< bytes of stream received so far (clamped to stream_size) */
    size_t position;      /**< bytes already read by the node */
    size_t max_chunk;     /**< largest read handed out; 0 = no limit */
    int random_chunks;    /**< 1: each read returns 1..min(max, max_chunk) bytes at random */
    uint32_t random_state; /**< xorshift32 state for random_chunks (nonzero) */
    size_t reads;          /**< node_hal_uart_read calls that returned bytes */

    /* CAN */
    uint32_t now_ms;      /**< stamped on each stored frame; set by the caller before node_step */
    int (*tx_accept)(void *context, size_t attempt, const ss_can_frame *frame); /**< 1 accept, 0 queue full */
    void *tx_context;
    size_t tx_attempts;   /**< node_hal_can_send calls */
    size_t tx_refused;
    ss_can_frame *frames;
    uint32_t *frame_ms;   /**< optional, same capacity as frames */
    size_t frame_capacity;
    size_t frame_count;
    size_t frames_overflow;
    void (*on_frame)(void *context, uint32_t now_ms, const ss_can_frame *frame);
    void *frame_context;
} node_host_hal_state;

extern node_host_hal_state node_host_hal;

/** Reset node_host_hal to an empty stream, no frame storage, every frame accepted. */
void node_host_hal_reset(void);

#ifdef __cplusplus
}
#endif

#endif /* NODE_HAL_HOST_H */
