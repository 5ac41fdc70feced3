/* Feature "direct": the direct pipeline from WT901 Euler angles (set-up and one frame). */
#include "sizes.h"

#define N SIZES_MODULES
static ss_robot app_robot;
static ss_real app_euler_deg[N + 1][3];
static ss_real app_joint_deg[N][2], app_twist_deg[N], app_xyz_mm[N + 1][3], app_rpy_deg[N + 1][3];

int main(void) {
    const ss_shape out = {&app_joint_deg[0][0], app_twist_deg, &app_xyz_mm[0][0], NULL, &app_rpy_deg[0][0]};
    ss_robot_settings s = ss_robot_settings_default;
    ss_status st;
    size_t stack;
    int i;
    s.modules = N;
    st = ss_robot_initialise(&app_robot, &s);
    if (st == SS_OK) st = ss_robot_set_module(&app_robot, 1, 30, 20);
    if (st == SS_OK) st = ss_robot_set_mounting(&app_robot, 0, app_euler_deg[0]);
    for (i = 0; i <= N; ++i) { /* a bent robot, so that no branch is skipped for zero angles */
        app_euler_deg[i][0] = (ss_real)(3 * i);
        app_euler_deg[i][1] = (ss_real)(-2 * i);
        app_euler_deg[i][2] = (ss_real)(5 * i);
    }
    ss_target_stack_paint();
    if (st == SS_OK) st = ss_shape_from_euler(&app_robot, &app_euler_deg[0][0], &out);
    stack = ss_target_stack_used();
    sizes_report("direct", sizeof app_robot,
                 sizeof app_euler_deg + sizeof app_joint_deg + sizeof app_twist_deg + sizeof app_xyz_mm + sizeof app_rpy_deg,
                 stack, (int)st);
    return st != SS_OK;
}
