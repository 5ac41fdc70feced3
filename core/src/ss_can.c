/*
 * The snakesense CAN protocol (docs/can.md) and WitMotion's own CAN frames.
 *
 * Identifier layout: 0x100 + 0x40 * kind + node, kind 0..3 (ss_can_kind), node 0..63,
 * so every identifier in 0x100..0x1FF is one of ours and the kind and node are its bits.
 */
#include "snakesense/ss_can.h"

#include <string.h>

static void put_word(uint8_t *bytes, int16_t value) {
    const unsigned u = (unsigned)(uint16_t)value;
    bytes[0] = (uint8_t)(u & 0xFFu);
    bytes[1] = (uint8_t)(u >> 8);
}

static int16_t get_word(const uint8_t *bytes) {
    const unsigned u = (unsigned)bytes[0] | ((unsigned)bytes[1] << 8);
    return u >= 0x8000u ? (int16_t)((long)u - 0x10000L) : (int16_t)u;
}

ss_status ss_can_pack(const ss_can_message *message, ss_can_frame *frame) {
    int k;
    if (message == NULL || frame == NULL) return SS_ERROR_ARGUMENT;
    if (message->node >= SS_CAN_MAX_NODES) return SS_ERROR_ARGUMENT;
    switch (message->kind) {
    case SS_CAN_EULER:
    case SS_CAN_GYRO:
    case SS_CAN_ACCEL:
        for (k = 0; k < 3; ++k) put_word(frame->data + 2 * k, message->raw[k]);
        frame->data[6] = message->counter;
        frame->data[7] = message->status;
        break;
    case SS_CAN_QUATERNION:
        for (k = 0; k < 4; ++k) put_word(frame->data + 2 * k, message->raw[k]);
        break;
    default: return SS_ERROR_ARGUMENT;
    }
    frame->id = SS_CAN_ID_EULER + 0x40u * (uint32_t)message->kind + message->node;
    frame->dlc = 8;
    return SS_OK;
}

ss_status ss_can_unpack(const ss_can_frame *frame, ss_can_message *message) {
    ss_can_message m;
    int k;
    if (frame == NULL || message == NULL) return SS_ERROR_ARGUMENT;
    if (frame->id < SS_CAN_ID_EULER || frame->id >= SS_CAN_ID_ACCEL + SS_CAN_MAX_NODES) return SS_ERROR_ARGUMENT;
    if (frame->dlc != 8) return SS_ERROR_RANGE;
    memset(&m, 0, sizeof m);
    m.kind = (ss_can_kind)((frame->id - SS_CAN_ID_EULER) >> 6);
    m.node = (uint8_t)(frame->id & 0x3Fu);
    if (m.kind == SS_CAN_QUATERNION) {
        for (k = 0; k < 4; ++k) m.raw[k] = get_word(frame->data + 2 * k);
    } else {
        for (k = 0; k < 3; ++k) m.raw[k] = get_word(frame->data + 2 * k);
        m.counter = frame->data[6];
        m.status = frame->data[7];
    }
    *message = m;
    return SS_OK;
}

ss_status ss_can_unpack_witmotion(const ss_can_frame *frame, uint8_t *type, int16_t word[3]) {
    int k;
    if (frame == NULL || type == NULL || word == NULL) return SS_ERROR_ARGUMENT;
    if (frame->dlc != 8 || frame->data[0] != 0x55u || frame->data[1] < 0x51u || frame->data[1] > 0x54u)
        return SS_ERROR_ARGUMENT;
    *type = frame->data[1];
    for (k = 0; k < 3; ++k) word[k] = get_word(frame->data + 2 + 2 * k);
    return SS_OK;
}
