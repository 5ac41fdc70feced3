#include "check.h"

#include <stdarg.h>
#include <stdio.h>

static int g_passed, g_failed;

int check(int ok, const char *format, ...) {
    if (ok) {
        ++g_passed;
    } else {
        va_list args;
        ++g_failed;
        printf("FAIL [%s] ", BUILD_NAME);
        va_start(args, format);
        vprintf(format, args);
        va_end(args);
        printf("\n");
    }
    return ok;
}

int check_summary(void) {
    printf("%d passed, %d failed\n", g_passed, g_failed);
    return g_failed == 0 ? 0 : 1;
}
