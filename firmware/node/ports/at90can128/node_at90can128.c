/*
 * snakesense sensor node on the AT90CAN128 (the AST-CAN485 board, 16 MHz), bare metal with
 * avr-libc: WT901 on USART1 at 115200 baud, snakesense frames on the on-chip CAN controller at
 * 1 Mbit/s, a 1 ms clock from Timer0. No Arduino core, no vendor library.
 *
 * COMPILED, NOT RUN: `make embedded` builds it with gcc-avr to measure flash and RAM
 * (build/embedded/report.json); it has not been run on a board or in a simulator. Register
 * names and bit timings follow the AT90CAN128 datasheet (sections "USART", "8-bit
 * Timer/Counter0", "CAN"); check them on the hardware before relying on this port.
 *
 *   avr-gcc -mmcu=at90can128 -Os -DF_CPU=16000000UL -DNODE_ID=3 -Ifirmware/node/include -Icore/include \
 *       firmware/node/ports/at90can128/node_at90can128.c firmware/node/src/node.c \
 *       core/src/ss_wt901.c core/src/ss_can.c -o node.elf
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "node.h"

#ifndef F_CPU
#define F_CPU 16000000UL
#endif
#ifndef NODE_ID
#define NODE_ID 0 /* 0..63: frames 0x100 + NODE_ID, ... (firmware/node/README.md) */
#endif
#define WT901_BAUD 115200UL

/* ---- 1 ms clock: Timer0 in CTC mode, F_CPU / 64 / 250 = 1 kHz at 16 MHz ---- */

static volatile uint32_t g_millis;

ISR(TIMER0_COMP_vect) { ++g_millis; }

static uint32_t millis(void) {
    uint32_t now;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { now = g_millis; }
    return now;
}

static void clock_start(void) {
    OCR0A = (uint8_t)(F_CPU / 64UL / 1000UL - 1UL);
    TCCR0A = (uint8_t)((1u << WGM01) | (1u << CS01) | (1u << CS00)); /* CTC, clk/64 */
    TIMSK0 = (uint8_t)(1u << OCIE0A);
}

/* ---- WT901 on USART1: receive interrupt into a ring buffer ---- */

#define RX_RING_BYTES 128u /* 11 ms of 115200 baud: node_step must run more often than that */

static volatile uint8_t g_rx_ring[RX_RING_BYTES];
static volatile uint8_t g_rx_head; /* written by the interrupt */
static volatile uint8_t g_rx_tail; /* written by node_hal_uart_read */

ISR(USART1_RX_vect) {
    const uint8_t byte = UDR1;
    const uint8_t next = (uint8_t)((g_rx_head + 1u) % RX_RING_BYTES);
    if (next != g_rx_tail) { /* full: the byte is lost, the parser resynchronises (RESYNC status) */
        g_rx_ring[g_rx_head] = byte;
        g_rx_head = next;
    }
}

static void uart_start(void) {
    /* double speed: UBRR = F_CPU / (8 * baud) - 1 = 16 at 16 MHz, 117647 baud (+2.1 %) */
    UBRR1 = (uint16_t)((F_CPU + 4UL * WT901_BAUD) / (8UL * WT901_BAUD) - 1UL);
    UCSR1A = (uint8_t)(1u << U2X1);
    UCSR1C = (uint8_t)((1u << UCSZ11) | (1u << UCSZ10)); /* 8N1 */
    UCSR1B = (uint8_t)((1u << RXCIE1) | (1u << RXEN1));
}

size_t node_hal_uart_read(uint8_t *buf, size_t max) {
    size_t n = 0;
    while (n < max && g_rx_tail != g_rx_head) { /* 8-bit indices: reads and writes are atomic */
        buf[n++] = g_rx_ring[g_rx_tail];
        g_rx_tail = (uint8_t)((g_rx_tail + 1u) % RX_RING_BYTES);
    }
    return n;
}

/* ---- CAN: MObs 0..TX_MOBS-1 as a transmit queue, 1 Mbit/s ---- */

#define TX_MOBS 6u /* of the controller's 15 message objects */
#define CAN_MOBS 15u

/* Bit timing at 16 MHz: Tscl = (BRP + 1) / F_CPU = 62.5 ns, a bit of 16 Tscl = 1 us:
 * Tsyns 1 + Tprs 7 + Tphs1 4 + Tphs2 4 (sample point 75 %), Tsjw 1. */
#define CAN_BRP 0u
#define CAN_PRS 6u  /* Tprs = PRS + 1 */
#define CAN_PHS1 3u /* Tphs1 = PHS1 + 1 */
#define CAN_PHS2 3u /* Tphs2 = PHS2 + 1 */
#define CAN_SJW 0u  /* Tsjw = SJW + 1 */
#define MOB_ERRORS ((1u << BERR) | (1u << SERR) | (1u << CERR) | (1u << FERR) | (1u << AERR))

static void can_start(void) {
    uint8_t mob;
    CANGCON = (uint8_t)(1u << SWRES);
    CANBT1 = (uint8_t)(CAN_BRP << 1);
    CANBT2 = (uint8_t)((CAN_SJW << 5) | (CAN_PRS << 1));
    CANBT3 = (uint8_t)((CAN_PHS2 << 4) | (CAN_PHS1 << 1));
    for (mob = 0; mob < CAN_MOBS; ++mob) { /* every MOb disabled, status cleared */
        CANPAGE = (uint8_t)(mob << MOBNB0);
        CANSTMOB = 0;
        CANCDMOB = 0;
    }
    CANGCON = (uint8_t)(1u << ENASTB);
    while (!(CANGSTA & (1u << ENFG))) {
    }
}

int node_hal_can_send(const ss_can_frame *frame) {
    uint8_t mob, k;
    for (mob = 0; mob < TX_MOBS; ++mob) {
        uint8_t busy;
        CANPAGE = (uint8_t)(mob << MOBNB0); /* AINC = 0: CANMSG auto-increments from byte 0 */
        busy = (uint8_t)(CANCDMOB & ((1u << CONMOB1) | (1u << CONMOB0)));
        if (busy && (CANSTMOB & ((1u << TXOK) | MOB_ERRORS))) { /* done (or failed): free it */
            CANCDMOB = 0;
            busy = 0;
        }
        if (busy) continue;
        CANSTMOB = 0;
        CANIDT1 = (uint8_t)(frame->id >> 3);          /* 11-bit identifier, bits 10..3 */
        CANIDT2 = (uint8_t)((frame->id & 0x7u) << 5); /* bits 2..0 */
        CANIDT3 = 0;
        CANIDT4 = 0; /* data frame (RTRTAG 0) */
        for (k = 0; k < frame->dlc && k < 8u; ++k) CANMSG = frame->data[k];
        CANCDMOB = (uint8_t)((1u << CONMOB0) | (frame->dlc & 0x0Fu)); /* transmit, standard id */
        return 0;
    }
    return -1; /* every transmit MOb is still busy: the node counts the drop */
}

int main(void) {
    static node_t node;
    node_config config;
    clock_start();
    uart_start();
    can_start();
    node_config_initialise(&config);
    config.node_id = NODE_ID;
    node_initialise(&node, &config);
    sei();
    for (;;) node_step(&node, millis());
}
