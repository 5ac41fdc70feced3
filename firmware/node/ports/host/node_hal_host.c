/* Host node HAL scripted from memory (node_hal_host.h). */
#include "node_hal_host.h"

#include <string.h>

node_host_hal_state node_host_hal;

void node_host_hal_reset(void)
{
    memset(&node_host_hal, 0, sizeof node_host_hal);
    node_host_hal.random_state = 2463534242u;
}

static uint32_t xorshift32(uint32_t *state)
{
    uint32_t x = *state != 0u ? *state : 2463534242u;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    *state = x;
    return x;
}

size_t node_hal_uart_read(uint8_t *buf, size_t max)
{
    node_host_hal_state *hal = &node_host_hal;
    const size_t available = hal->available < hal->stream_size ? hal->available : hal->stream_size;
    size_t n;
    if (buf == NULL || max == 0u || hal->position >= available) {
        return 0u;
    }
    n = available - hal->position;
    if (n > max) {
        n = max;
    }
    if (hal->max_chunk != 0u && n > hal->max_chunk) {
        n = hal->max_chunk;
    }
    if (hal->random_chunks) {
        n = 1u + xorshift32(&hal->random_state) % n;
    }
    memcpy(buf, hal->stream + hal->position, n);
    hal->position += n;
    hal->reads++;
    return n;
}

int node_hal_can_send(const ss_can_frame *frame)
{
    node_host_hal_state *hal = &node_host_hal;
    const size_t attempt = hal->tx_attempts++;
    if (hal->tx_accept != NULL && !hal->tx_accept(hal->tx_context, attempt, frame)) {
        hal->tx_refused++;
        return -1;
    }
    if (hal->frame_count < hal->frame_capacity && hal->frames != NULL) {
        hal->frames[hal->frame_count] = *frame;
        if (hal->frame_ms != NULL) {
            hal->frame_ms[hal->frame_count] = hal->now_ms;
        }
        hal->frame_count++;
    } else {
        hal->frames_overflow++;
    }
    if (hal->on_frame != NULL) {
        hal->on_frame(hal->frame_context, hal->now_ms, frame);
    }
    return 0;
}
