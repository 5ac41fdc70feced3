// snakesense sensor node for an Arduino-compatible CAN board: WT901 on a UART in, snakesense CAN
// frames out (firmware/node/README.md).
//
// UNTESTED ON HARDWARE. Written against the arduino-CAN library's API (CAN.begin, beginPacket,
// write, endPacket: MCP2515 boards and the ESP32's controller); it has been compiled here only
// against stand-in headers with those signatures, never with the Arduino core, and never run.
// The AST-CAN485 (AT90CAN128, on-chip CAN) needs its vendor's ASTCanLib instead of arduino-CAN:
// only node_hal_can_send and the CAN.begin line change.
//
// Before building: run ../prepare.sh, which copies node.c/node.h and the core's ss_wt901 and
// ss_can sources into src/ next to this file (the IDE compiles src/ with the sketch).
// Set the WT901 to 115200 baud and 100 Hz first (snakesense wt901 PORT set-rate 100 ...).

#include <CAN.h>

#include "src/node.h"

#define NODE_ID 0           // 0..63: this node's CAN frames are 0x100 + NODE_ID, ...
#define WT901_SERIAL Serial1
#define WT901_BAUD 115200
#define CAN_BITRATE 1000E3  // snakesense default: 1 Mbit/s

static node_t node;

// HAL: the bytes the WT901 sent since the last call, without waiting.
size_t node_hal_uart_read(uint8_t *buf, size_t max)
{
    size_t n = 0;
    while (n < max && WT901_SERIAL.available() > 0) {
        buf[n++] = (uint8_t)WT901_SERIAL.read();
    }
    return n;
}

// HAL: queue one frame; non-zero when it was not sent (the node counts the drop).
// arduino-CAN's endPacket returns 1 once the controller has sent the frame (it waits for
// it, about 0.13 ms at 1 Mbit/s) and 0 on an error.
int node_hal_can_send(const ss_can_frame *frame)
{
    if (!CAN.beginPacket((int)frame->id)) {
        return -1;
    }
    CAN.write(frame->data, frame->dlc);
    return CAN.endPacket() ? 0 : -1;
}

void setup()
{
    node_config config;
    WT901_SERIAL.begin(WT901_BAUD);
    while (!CAN.begin(CAN_BITRATE)) {
        delay(100);  // no CAN controller answering: retry, the host sees the node missing
    }
    node_config_initialise(&config);
    config.node_id = NODE_ID;
    node_initialise(&node, &config);
}

void loop()
{
    // At 115200 baud the default 64-byte serial RX buffer fills in 5.5 ms: keep loop() short.
    node_step(&node, millis());
}
