/*
 * The HIL firmware: the shape-sensing MCU of the paper's HIL set-up (Section 4.1), on an
 * STM32F405 (QEMU -M netduinoplus2, whose USART1 is QEMU's first -serial).
 *
 * It receives a robot config and then frames of n+1 sensor Euler angles over USART1 (protocol:
 * protocol.h, docs/embedded.md), computes each frame with the core (ss_shape_from_euler, in the
 * precision it was built with) and sends the shape back: joint angles, twists, the positions and
 * orientations (Euler angles and rotation matrices) of P1..Pn and G, and the CPU cycles the frame
 * took (SysTick).
 *
 * Bytes come in by the USART1 receive interrupt into a ring buffer, so none are lost while a
 * frame is computed; replies go out by polling. Under QEMU the USART needs no clock or pin
 * set-up; on a board enable USART1's clock and pins (PA9/PA10, AF7) first. Nothing here
 * allocates or uses stdio: bad input gets an 'e' reply, never a crash.
 */
#include <string.h>

#include "protocol.h"
#include "snakesense/snakesense.h"
#include "target.h"

#ifndef SS_HIL_BUILD
#define SS_HIL_BUILD "unknown build"
#endif

/* ---- board: STM32F405 USART1 and NVIC (RM0090 sections 30.6 and 12) ---- */

#define USART1_SR (*(volatile uint32_t *)0x40011000u)
#define USART1_DR (*(volatile uint32_t *)0x40011004u)
#define USART1_BRR (*(volatile uint32_t *)0x40011008u)
#define USART1_CR1 (*(volatile uint32_t *)0x4001100Cu)
#define USART_SR_RXNE (1u << 5)
#define USART_SR_TXE (1u << 7)
#define USART_CR1_UE (1u << 13)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RE (1u << 2)
#define NVIC_ISER1 (*(volatile uint32_t *)0xE000E104u)
#define USART1_IRQ 37u

#define CPU_HZ 168000000u /* the STM32F405's maximum, and QEMU's netduinoplus2 SYSCLK */
#define APB2_HZ (CPU_HZ / 2u)
#define BAUD 115200u      /* on a board; QEMU's serial line has no speed */

#define RX_RING_BYTES 4096u

static volatile uint8_t g_rx_ring[RX_RING_BYTES];
static volatile uint32_t g_rx_head; /* written by the interrupt */
static volatile uint32_t g_rx_overflows;
static volatile uint32_t g_rx_tail; /* written by the main loop */

void ss_target_irq(void) { /* the only interrupt enabled: USART1 */
    while (USART1_SR & USART_SR_RXNE) {
        const uint8_t byte = (uint8_t)USART1_DR; /* reading DR clears RXNE (and an overrun) */
        const uint32_t next = (g_rx_head + 1u) % RX_RING_BYTES;
        if (next == g_rx_tail) {
            ++g_rx_overflows;
        } else {
            g_rx_ring[g_rx_head] = byte;
            g_rx_head = next;
        }
    }
}

static void uart_start(void) {
    USART1_BRR = (APB2_HZ + BAUD / 2u) / BAUD;
    USART1_CR1 = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_ISER1 = 1u << (USART1_IRQ - 32u);
}

static int uart_get(uint8_t *byte) {
    if (g_rx_tail == g_rx_head) return 0;
    *byte = g_rx_ring[g_rx_tail];
    g_rx_tail = (g_rx_tail + 1u) % RX_RING_BYTES;
    return 1;
}

static void uart_put(uint8_t byte) {
    while (!(USART1_SR & USART_SR_TXE)) {
    }
    USART1_DR = byte;
}

/* ---- messages ---- */

#define REAL_BYTES ((uint32_t)sizeof(ss_real))
/* Largest payload in: a config of SS_MAX_MODULES modules with mountings. */
#define HIL_MAX_PAYLOAD (4u + (2u * SS_MAX_MODULES + 6u + 3u * (SS_MAX_MODULES + 1u)) * REAL_BYTES)
/* Largest reply: a shape. */
#define HIL_MAX_REPLY (12u + (3u * SS_MAX_MODULES + 15u * (SS_MAX_MODULES + 1u)) * REAL_BYTES)

static uint16_t crc16_add(uint16_t crc, uint8_t byte) {
    int bit;
    crc = (uint16_t)(crc ^ (uint16_t)(byte << 8));
    for (bit = 0; bit < 8; ++bit) crc = (uint16_t)((crc & 0x8000u) ? ((unsigned)crc << 1) ^ 0x1021u : (unsigned)crc << 1);
    return crc;
}

static void send(uint8_t type, const uint8_t *payload, uint32_t length) {
    const uint8_t header[5] = {HIL_SYNC, HIL_SYNC, type, (uint8_t)length, (uint8_t)(length >> 8)};
    uint16_t crc = 0xFFFFu;
    uint32_t k;
    for (k = 0; k < 5u; ++k) {
        if (k >= 2u) crc = crc16_add(crc, header[k]);
        uart_put(header[k]);
    }
    for (k = 0; k < length; ++k) {
        crc = crc16_add(crc, payload[k]);
        uart_put(payload[k]);
    }
    uart_put((uint8_t)crc);
    uart_put((uint8_t)(crc >> 8));
}

static void put_u32(uint8_t *p, uint32_t v) {
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

static uint8_t g_reply[HIL_MAX_REPLY];

static void send_error(uint8_t code, uint8_t type) {
    const uint8_t payload[4] = {code, type, 0, 0};
    send('e', payload, 4u);
}

static void send_hello(void) {
    static const char build[] = SS_HIL_BUILD " gcc " __VERSION__;
    g_reply[0] = HIL_PROTOCOL_VERSION;
    g_reply[1] = (uint8_t)REAL_BYTES;
    g_reply[2] = (uint8_t)SS_MAX_MODULES;
    g_reply[3] = 0;
    put_u32(g_reply + 4, CPU_HZ);
    memcpy(g_reply + 8, build, sizeof build - 1u);
    send('h', g_reply, 8u + (uint32_t)sizeof build - 1u);
}

/* ---- the robot and one frame ---- */

static ss_robot g_robot;
static int g_robot_ready;
static ss_real g_euler_deg[(SS_MAX_MODULES + 1) * 3];
static ss_real g_joint_deg[SS_MAX_MODULES * 2], g_twist_deg[SS_MAX_MODULES];
static ss_real g_xyz_mm[(SS_MAX_MODULES + 1) * 3], g_rpy_deg[(SS_MAX_MODULES + 1) * 3];
static ss_real g_p0_from_body[(SS_MAX_MODULES + 1) * 9];

static ss_real get_real(const uint8_t *p) {
    ss_real v;
    memcpy(&v, p, sizeof v); /* both ends little-endian IEEE 754 */
    return v;
}

static void send_config_result(ss_status status, uint8_t stage, int index) {
    const uint8_t payload[4] = {(uint8_t)status, stage, (uint8_t)index, 0};
    send('c', payload, 4u);
}

static void on_config(const uint8_t *p, uint32_t length) {
    const int n = p[0], mounting = p[2] & 1u;
    const uint32_t expected = 4u + (2u * (uint32_t)n + 6u + (mounting ? 3u * ((uint32_t)n + 1u) : 0u)) * REAL_BYTES;
    const uint8_t *d1 = p + 4, *d2 = d1 + (size_t)n * REAL_BYTES, *tool = d2 + (size_t)n * REAL_BYTES;
    const uint8_t *mount = tool + 6u * REAL_BYTES;
    ss_robot_settings s = ss_robot_settings_default;
    ss_status st;
    int j, k;
    g_robot_ready = 0;
    if (length != expected) {
        send_config_result(SS_ERROR_ARGUMENT, HIL_STAGE_LENGTH, 0);
        return;
    }
    s.modules = n;
    s.joint_order = (ss_joint_order)p[1];
    if (n > 0) {
        s.d1_mm = get_real(d1);
        s.d2_mm = get_real(d2);
    }
    for (k = 0; k < 3; ++k) {
        s.tool_xyz_mm[k] = get_real(tool + (size_t)k * REAL_BYTES);
        s.tool_rpy_deg[k] = get_real(tool + (size_t)(3 + k) * REAL_BYTES);
    }
    st = ss_robot_initialise(&g_robot, &s);
    if (st != SS_OK) {
        send_config_result(st, HIL_STAGE_INITIALISE, 0);
        return;
    }
    for (j = 0; j < n; ++j) {
        st = ss_robot_set_module(&g_robot, j + 1, get_real(d1 + (size_t)j * REAL_BYTES),
                                 get_real(d2 + (size_t)j * REAL_BYTES));
        if (st != SS_OK) {
            send_config_result(st, HIL_STAGE_MODULE, j + 1);
            return;
        }
    }
    for (j = 0; mounting && j <= n; ++j) {
        ss_real rpy[3];
        for (k = 0; k < 3; ++k) rpy[k] = get_real(mount + (size_t)(3 * j + k) * REAL_BYTES);
        st = ss_robot_set_mounting(&g_robot, j, rpy);
        if (st != SS_OK) {
            send_config_result(st, HIL_STAGE_MOUNTING, j);
            return;
        }
    }
    g_robot_ready = 1;
    send_config_result(SS_OK, HIL_STAGE_OK, 0);
}

static uint8_t *put_reals(uint8_t *p, const ss_real *v, size_t count) {
    memcpy(p, v, count * sizeof *v);
    return p + count * sizeof *v;
}

static void on_frame(const uint8_t *p, uint32_t length) {
    const ss_shape out = {g_joint_deg, g_twist_deg, g_xyz_mm, g_p0_from_body, g_rpy_deg};
    size_t n, values;
    uint32_t t0, t1;
    ss_status st;
    uint8_t *q;
    if (!g_robot_ready) {
        send_error(HIL_ERROR_NO_ROBOT, 'F');
        return;
    }
    n = (size_t)g_robot.modules;
    values = 3u * (n + 1u);
    if (length != 4u + values * REAL_BYTES) {
        send_error(HIL_ERROR_LENGTH, 'F');
        return;
    }
    memcpy(g_euler_deg, p + 4, values * REAL_BYTES);
    t0 = ss_target_systick();
    st = ss_shape_from_euler(&g_robot, g_euler_deg, &out);
    t1 = ss_target_systick();
    memcpy(g_reply, p, 4u); /* the sequence number */
    g_reply[4] = (uint8_t)st;
    g_reply[5] = g_reply[6] = g_reply[7] = 0;
    put_u32(g_reply + 8, (t0 - t1) & 0xFFFFFFu);
    q = g_reply + 12;
    if (st == SS_OK) {
        q = put_reals(q, g_joint_deg, 2u * n);
        q = put_reals(q, g_twist_deg, n);
        q = put_reals(q, g_xyz_mm, 3u * (n + 1u));
        q = put_reals(q, g_rpy_deg, 3u * (n + 1u));
        q = put_reals(q, g_p0_from_body, 9u * (n + 1u));
    }
    send('s', g_reply, (uint32_t)(q - g_reply));
}

/* ---- the receive state machine ---- */

static uint8_t g_message[HIL_MAX_PAYLOAD];

typedef enum { WAIT_SYNC1, WAIT_SYNC2, HEADER, PAYLOAD, CRC } rx_state;

static void dispatch(uint8_t type, const uint8_t *payload, uint32_t length) {
    switch (type) {
    case 'H':
        if (length == 0u) send_hello();
        else send_error(HIL_ERROR_LENGTH, type);
        break;
    case 'C':
        if (length >= 4u) on_config(payload, length);
        else send_error(HIL_ERROR_LENGTH, type);
        break;
    case 'F':
        if (length >= 4u) on_frame(payload, length);
        else send_error(HIL_ERROR_LENGTH, type);
        break;
    default: send_error(HIL_ERROR_TYPE, type); break;
    }
}

int main(void) {
    rx_state state = WAIT_SYNC1;
    uint8_t header[3] = {0, 0, 0}, crc_bytes[2] = {0, 0};
    uint32_t length = 0, got = 0;
    uint16_t crc = 0;
    ss_target_systick_start();
    uart_start();
    send_hello();
    for (;;) {
        uint8_t b;
        if (!uart_get(&b)) continue;
        switch (state) {
        case WAIT_SYNC1: state = b == HIL_SYNC ? WAIT_SYNC2 : WAIT_SYNC1; break;
        case WAIT_SYNC2:
            state = b == HIL_SYNC ? HEADER : WAIT_SYNC1;
            got = 0;
            break;
        case HEADER:
            header[got++] = b;
            if (got < 3u) break;
            length = (uint32_t)header[1] | (uint32_t)header[2] << 8;
            if (length > HIL_MAX_PAYLOAD) {
                send_error(HIL_ERROR_TOO_LONG, header[0]);
                state = WAIT_SYNC1;
                break;
            }
            crc = crc16_add(crc16_add(crc16_add(0xFFFFu, header[0]), header[1]), header[2]);
            got = 0;
            state = length ? PAYLOAD : CRC;
            break;
        case PAYLOAD:
            g_message[got++] = b;
            crc = crc16_add(crc, b);
            if (got == length) {
                got = 0;
                state = CRC;
            }
            break;
        case CRC:
            crc_bytes[got++] = b;
            if (got < 2u) break;
            if (((uint16_t)crc_bytes[0] | (uint16_t)(crc_bytes[1] << 8)) != crc) send_error(HIL_ERROR_CRC, header[0]);
            else dispatch(header[0], g_message, length);
            state = WAIT_SYNC1;
            break;
        }
    }
}
