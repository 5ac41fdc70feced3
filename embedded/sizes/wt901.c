/* Feature "wt901": the WT901 serial codec (streaming parser, packet and command encoders). */
#include "sizes.h"

static ss_wt901_parser app_parser;
static uint8_t app_bytes[2 * SS_WT901_PACKET_SIZE + 5];
static ss_wt901_packet app_packet;

int main(void) {
    static const int16_t words[4] = {100, -200, 300, 0};
    size_t used = 0, stack;
    int complete = 0, packets = 0;
    ss_wt901_parser_initialise(&app_parser);
    ss_wt901_encode(SS_WT901_ANGLE, words, app_bytes);
    ss_wt901_encode(SS_WT901_QUATERNION, words, app_bytes + SS_WT901_PACKET_SIZE);
    ss_wt901_command(SS_WT901_REG_RRATE, SS_WT901_RATE_100HZ, app_bytes + 2 * SS_WT901_PACKET_SIZE);
    ss_target_stack_paint();
    while (used < sizeof app_bytes) {
        used += ss_wt901_parse(&app_parser, app_bytes + used, sizeof app_bytes - used, &app_packet, &complete);
        packets += complete;
    }
    stack = ss_target_stack_used();
    sizes_report("wt901", sizeof app_parser, sizeof app_packet, stack, packets == 2 ? 0 : 1);
    return packets != 2;
}
