/* Feature "can": the snakesense CAN protocol (pack, unpack) and WitMotion CAN frames. */
#include "sizes.h"

static ss_can_frame app_frame;
static ss_can_message app_message;

int main(void) {
    ss_can_message m = {SS_CAN_EULER, 7, {100, -200, 300, 0}, 1, 0};
    int16_t words[3];
    uint8_t type = 0;
    ss_status st;
    size_t stack;
    ss_target_stack_paint();
    st = ss_can_pack(&m, &app_frame);
    if (st == SS_OK) st = ss_can_unpack(&app_frame, &app_message);
    app_frame.data[0] = 0x55;
    app_frame.data[1] = SS_WT901_ANGLE;
    if (st == SS_OK) st = ss_can_unpack_witmotion(&app_frame, &type, words);
    stack = ss_target_stack_used();
    sizes_report("can", 0, sizeof app_frame + sizeof app_message, stack, (int)st);
    return st != SS_OK;
}
