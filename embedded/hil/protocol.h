/*
 * The HIL link between a host and the shape-sensing MCU (docs/embedded.md, "The HIL protocol").
 * The firmware (hil/firmware.c) implements the target side, src/snakesense/validate/target_qemu.py
 * the host side.
 *
 * Every message, both directions:
 *     'S' 'S' | type (1) | length (2, LE) | payload (length bytes) | crc (2, LE)
 * crc: CRC-16/CCITT-FALSE (polynomial 0x1021, initial 0xFFFF, no reflection, no final xor)
 * over type, the two length bytes and the payload. Numbers are little-endian; "real" is the
 * firmware's ss_real (4 bytes in a float build, 8 in a double build: the hello says which).
 *
 * Host -> target
 *   'H' hello request      (empty)
 *   'C' robot config       u8 modules n, u8 joint_order (0 "yx", 1 "xy"), u8 flags (bit 0: mounting
 *                          follows), u8 0; real d1_mm[n], d2_mm[n], tool_xyz_mm[3], tool_rpy_deg[3];
 *                          with flag bit 0: real mounting_rpy_deg[n+1][3] (platform_from_sensor)
 *   'F' frame              u32 sequence; real euler_deg[n+1][3] (WT901 roll, pitch, yaw of P0..Pn)
 * Target -> host
 *   'h' hello              u8 protocol version, u8 real bytes, u8 SS_MAX_MODULES, u8 0, u32 CPU clock Hz,
 *                          then the build in ASCII (no NUL): precision, optimisation, compiler
 *   'c' config result      u8 ss_status, u8 stage (HIL_STAGE_*), u8 module or platform index, u8 0
 *   's' shape              u32 sequence, u8 ss_status, u8 0, u8 0, u8 0, u32 cycles (SysTick at the CPU
 *                          clock around ss_shape_from_euler, interrupts included); if the status is 0:
 *                          real joint_deg[n][2], twist_deg[n], xyz_mm[n+1][3], rpy_deg[n+1][3],
 *                          p0_from_body[n+1][9] (row-major rotation matrices; bodies P1..Pn then G,
 *                          in P0)
 *   'e' error              u8 HIL_ERROR_*, u8 the type of the message it concerns (0 if unknown), u16 0
 * The target sends a hello when it starts, and answers every complete message with exactly one
 * reply ('h', 'c', 's' or 'e'). After an error it looks for the next 'S' 'S'.
 */
#ifndef SS_HIL_PROTOCOL_H
#define SS_HIL_PROTOCOL_H

#define HIL_PROTOCOL_VERSION 2u /* 2: the shape carries the rotation matrices too */
#define HIL_SYNC 0x53u /* 'S', twice */
#define HIL_HEADER_BYTES 5u /* sync, sync, type, length (2) */
#define HIL_CRC_BYTES 2u

#define HIL_STAGE_OK 0u
#define HIL_STAGE_INITIALISE 1u   /* ss_robot_initialise refused the settings */
#define HIL_STAGE_MODULE 2u       /* ss_robot_set_module refused module `index` (1..n) */
#define HIL_STAGE_MOUNTING 3u     /* ss_robot_set_mounting refused platform `index` (0..n) */
#define HIL_STAGE_LENGTH 4u       /* the payload's length does not match its n and flags */

#define HIL_ERROR_CRC 1u          /* the CRC did not match */
#define HIL_ERROR_TYPE 2u         /* unknown message type */
#define HIL_ERROR_LENGTH 3u       /* the payload's length is wrong for its type (a frame: for the robot's n) */
#define HIL_ERROR_NO_ROBOT 4u     /* a frame before a config the target accepted */
#define HIL_ERROR_TOO_LONG 5u     /* length beyond the largest message (HIL_MAX_PAYLOAD) */

#endif /* SS_HIL_PROTOCOL_H */
