/* The empty program the feature images start from (start-up, vector table, semihosting). */
#include "sizes.h"

int main(void) {
    ss_target_stack_paint();
    sizes_report("baseline", 0, 0, ss_target_stack_used(), 0);
    return 0;
}
