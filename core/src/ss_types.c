#include "snakesense/ss_types.h"

const char *ss_status_string(ss_status status) {
    switch (status) {
    case SS_OK: return "ok";
    case SS_ERROR_ARGUMENT: return "invalid argument";
    case SS_ERROR_NOT_FINITE: return "input is NaN or infinite";
    case SS_ERROR_NOT_UNIT: return "quaternion is not of unit norm";
    case SS_ERROR_RANGE: return "value out of range";
    }
    return "unknown status";
}
