/**
 * @file ss_can.h
 * @brief The snakesense CAN protocol (docs/can.md, snakesense.dbc) and WitMotion's own CAN frames.
 *
 * Standard 11-bit identifiers, node k = 0..63:
 *   0x100 + k  Euler        roll, pitch, yaw int16 LE (WT901 units: raw * 180 / 32768 deg), counter, status
 *   0x140 + k  quaternion   w, x, y, z int16 LE (raw / 32768)
 *   0x180 + k  angular rate wx, wy, wz int16 LE (raw * 2000 / 32768 deg/s), counter, status
 *   0x1C0 + k  acceleration ax, ay, az int16 LE (raw * 16 / 32768 g), counter, status
 * All DLC 8. WitMotion CAN sensors send `55 TYPE` + three int16 LE words in an 8-byte
 * frame on an identifier of their own, which the robot file maps to a platform.
 */
#ifndef SS_CAN_H
#define SS_CAN_H

#include <stdint.h>

#include "ss_types.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SS_CAN_MAX_NODES 64
#define SS_CAN_ID_EULER 0x100u
#define SS_CAN_ID_QUATERNION 0x140u
#define SS_CAN_ID_GYRO 0x180u
#define SS_CAN_ID_ACCEL 0x1C0u

/** Status bit flags carried in Euler, rate and acceleration frames. */
#define SS_CAN_STATUS_SENSOR_TIMEOUT 0x01u   /**< the node heard nothing from its WT901 for its timeout */
#define SS_CAN_STATUS_CHECKSUM_ERRORS 0x02u  /**< the node saw WT901 checksum errors since its last frame */
#define SS_CAN_STATUS_RESYNC 0x04u           /**< the node skipped bytes to resynchronise since its last frame */

/** A classic CAN frame. */
typedef struct {
    uint32_t id;     /**< 11-bit standard identifier */
    uint8_t dlc;     /**< data length code, 0..8 */
    uint8_t data[8];
} ss_can_frame;

typedef enum {
    SS_CAN_EULER = 0,
    SS_CAN_QUATERNION = 1,
    SS_CAN_GYRO = 2,
    SS_CAN_ACCEL = 3
} ss_can_kind;

/** One decoded snakesense message. */
typedef struct {
    ss_can_kind kind;
    uint8_t node;    /**< 0..63 */
    int16_t raw[4];  /**< three words (four for a quaternion), WT901 units */
    uint8_t counter; /**< +1 per sample, wraps (not in quaternion frames: 0) */
    uint8_t status;  /**< SS_CAN_STATUS_* (not in quaternion frames: 0) */
} ss_can_message;

/**
 * Build the frame of a message: id 0x100 + 0x40 * kind + node, DLC 8. Euler, rate and
 * acceleration frames carry raw[0..2], counter, status (raw[3] is ignored); quaternion
 * frames carry raw[0..3] (counter and status are ignored).
 * @return SS_ERROR_ARGUMENT for a node >= 64, an unknown kind or a NULL pointer; the frame
 *         is untouched on error.
 */
ss_status ss_can_pack(const ss_can_message *message, ss_can_frame *frame);

/**
 * Decode a snakesense frame. Every identifier 0x100..0x1FF is ours (kind = bits 7..6 of
 * id - 0x100, node = bits 5..0). Words not in the frame (raw[3] of three-word kinds) and
 * the counter and status of quaternion frames come out as 0.
 * @return SS_OK; SS_ERROR_ARGUMENT when the identifier is not one of ours (or a pointer is
 *         NULL); SS_ERROR_RANGE when the DLC is not 8. The message is untouched on error.
 */
ss_status ss_can_unpack(const ss_can_frame *frame, ss_can_message *message);

/**
 * Decode a WitMotion CAN sensor frame: DLC 8, data[0] = 0x55, data[1] = packet type
 * (0x51..0x54: acceleration, angular rate, angle, magnetic field, scaled as in ss_wt901.h),
 * then three int16 LE words. The identifier is not looked at (the robot file maps it).
 * @return SS_ERROR_ARGUMENT if it is not such a frame (type and word untouched).
 */
ss_status ss_can_unpack_witmotion(const ss_can_frame *frame, uint8_t *type, int16_t word[3]);

#ifdef __cplusplus
}
#endif

#endif /* SS_CAN_H */
