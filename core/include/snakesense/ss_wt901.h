/**
 * @file ss_wt901.h
 * @brief WitMotion WT901 serial protocol: a streaming packet parser and the command encoder.
 *
 * The sensor sends 11-byte packets: 0x55, a type byte, four int16 little-endian words,
 * and a checksum (low byte of the sum of the first 10 bytes). The parser takes bytes in
 * any split, resynchronises after garbage or a bad checksum, counts what it skipped and
 * never reads or writes out of bounds. Protocol reference and datasheet sections:
 * docs/wt901.md.
 */
#ifndef SS_WT901_H
#define SS_WT901_H

#include <stdint.h>

#include "ss_types.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SS_WT901_PACKET_SIZE 11
#define SS_WT901_HEADER 0x55

/** Packet types (the byte after 0x55). */
typedef enum {
    SS_WT901_TIME = 0x50,       /**< YY MM DD hh mm ss msL msH (bytes, not words) */
    SS_WT901_ACCEL = 0x51,      /**< ax ay az (raw / 32768 * 16 g), temperature (raw / 100 degC) */
    SS_WT901_GYRO = 0x52,       /**< wx wy wz (raw / 32768 * 2000 deg/s), temperature */
    SS_WT901_ANGLE = 0x53,      /**< roll pitch yaw (raw / 32768 * 180 deg), version */
    SS_WT901_MAG = 0x54,        /**< hx hy hz (raw counts), temperature */
    SS_WT901_QUATERNION = 0x59  /**< q0 q1 q2 q3 = w x y z (raw / 32768) */
} ss_wt901_type;

/** One decoded packet: its type and its four words as sent (for TIME: data[8] holds the bytes). */
typedef struct {
    uint8_t type;     /**< ss_wt901_type */
    int16_t word[4];  /**< the four little-endian int16 words */
    uint8_t data[8];  /**< the same 8 payload bytes, raw */
} ss_wt901_packet;

/**
 * Streaming parser state and counters. Caller-owned; fill with ss_wt901_parser_initialise.
 *
 * Every byte fed is, in the end, exactly one of: part of a returned packet, counted in
 * bytes_skipped, or still held in buffer (at most 10 bytes, a packet not yet complete).
 * A candidate packet whose checksum fails is not dropped whole: the held bytes after its
 * 0x55 are rescanned for the next 0x55, which starts the next candidate, so a packet that
 * begins inside a false candidate is still found. Counters wrap at 2^32.
 */
typedef struct {
    uint8_t buffer[SS_WT901_PACKET_SIZE];
    uint8_t length;           /**< bytes of a candidate packet held in buffer (0..10; buffer[0] is 0x55) */
    uint32_t packets;         /**< packets returned (checksum good), unknown types included */
    uint32_t bytes_skipped;   /**< bytes discarded: before a 0x55, or of a candidate whose checksum failed */
    uint32_t checksum_errors; /**< candidate packets (11 bytes from a 0x55) rejected for their checksum */
    uint32_t unknown_types;   /**< returned packets of a type not in ss_wt901_type (also in packets) */
} ss_wt901_parser;

/** Empty the buffer and zero the counters. */
void ss_wt901_parser_initialise(ss_wt901_parser *parser);

/**
 * Feed up to `size` bytes. Consumes bytes until one packet is complete or the input is used up.
 * @return the number of bytes consumed (<= size); *complete is 1 when `packet` was filled.
 * Call again with the rest of the input until it is all consumed. Any split of the same
 * stream into calls gives the same packets and counters. A NULL parser, packet or complete
 * (or NULL data with size > 0) consumes nothing and returns 0.
 */
size_t ss_wt901_parse(ss_wt901_parser *parser, const uint8_t *data, size_t size, ss_wt901_packet *packet,
                      int *complete);

/** Encode one complete packet (for simulators and tests): 11 bytes with the checksum. */
void ss_wt901_encode(uint8_t type, const int16_t word[4], uint8_t out[SS_WT901_PACKET_SIZE]);

/** Scale factors from raw words to units. */
#define SS_WT901_DEG_PER_LSB (180.0 / 32768.0)
#define SS_WT901_G_PER_LSB (16.0 / 32768.0)
#define SS_WT901_DPS_PER_LSB (2000.0 / 32768.0)
#define SS_WT901_QUATERNION_PER_LSB (1.0 / 32768.0)

/** The command frame FF AA reg lo hi (5 bytes) that writes `value` to register `reg`. */
void ss_wt901_command(uint8_t reg, uint16_t value, uint8_t out[5]);

/* Registers and values for ss_wt901_command; docs/wt901.md cites the datasheet section of each. */
#define SS_WT901_REG_SAVE 0x00      /**< SAVE: write SS_WT901_SAVE_* */
#define SS_WT901_REG_CALSW 0x01     /**< CALSW: calibration mode, SS_WT901_CALSW_* */
#define SS_WT901_REG_RSW 0x02       /**< RSW: output content, OR of SS_WT901_RSW_* */
#define SS_WT901_REG_RRATE 0x03     /**< RRATE: output rate, SS_WT901_RATE_* */
#define SS_WT901_REG_BAUD 0x04      /**< BAUD: serial baud rate code */
#define SS_WT901_REG_KEY 0x69       /**< KEY: write SS_WT901_KEY_UNLOCK before other writes (newer firmware) */
#define SS_WT901_KEY_UNLOCK 0xB588u /**< FF AA 69 88 B5 */

#define SS_WT901_SAVE_CONFIGURATION 0x0000u /**< keep the current settings over power cycles */
#define SS_WT901_SAVE_RESTART 0x00FFu       /**< restart the sensor */

#define SS_WT901_CALSW_NORMAL 0x0000u   /**< back to normal mode: ends any calibration */
#define SS_WT901_CALSW_ACCEL 0x0001u    /**< accelerometer calibration (sensor still and level) */
#define SS_WT901_CALSW_ZERO_YAW 0x0004u /**< set the heading (z-axis angle) to zero */
#define SS_WT901_CALSW_MAG 0x0007u      /**< start magnetometer calibration; end with CALSW_NORMAL */

#define SS_WT901_RATE_0_2HZ 0x01u
#define SS_WT901_RATE_0_5HZ 0x02u
#define SS_WT901_RATE_1HZ 0x03u
#define SS_WT901_RATE_2HZ 0x04u
#define SS_WT901_RATE_5HZ 0x05u
#define SS_WT901_RATE_10HZ 0x06u /**< factory default */
#define SS_WT901_RATE_20HZ 0x07u
#define SS_WT901_RATE_50HZ 0x08u
#define SS_WT901_RATE_100HZ 0x09u
#define SS_WT901_RATE_200HZ 0x0Bu
#define SS_WT901_RATE_SINGLE 0x0Cu /**< one output on request */
#define SS_WT901_RATE_NONE 0x0Du   /**< no output */

/** RSW bits: bit (type - 0x50) enables packet type `type`. */
#define SS_WT901_RSW_TIME 0x0001u
#define SS_WT901_RSW_ACCEL 0x0002u
#define SS_WT901_RSW_GYRO 0x0004u
#define SS_WT901_RSW_ANGLE 0x0008u
#define SS_WT901_RSW_MAG 0x0010u
#define SS_WT901_RSW_QUATERNION 0x0200u

#ifdef __cplusplus
}
#endif

#endif /* SS_WT901_H */
