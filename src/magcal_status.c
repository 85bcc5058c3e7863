/* SPDX-License-Identifier: Apache-2.0 */
/* Names of the status codes and flags of magcal_status.h, generated from its
 * lists, and the rejection index of the sample counters. Integer only. */
#include "magcal/magcal_status.h"

#include <stddef.h>

const char *magcal_status_str(magcal_status_t status)
{
    switch (status) {
#define MAGCAL_STATUS_NAME_(name, value)                                                                               \
    case name: return #name;
        MAGCAL_STATUS_LIST(MAGCAL_STATUS_NAME_)
#undef MAGCAL_STATUS_NAME_
    default: return "MAGCAL_UNKNOWN";
    }
}

const char *magcal_flag_str(uint32_t flag)
{
#define MAGCAL_FLAG_NAME_(name)                                                                                        \
    if (flag == (name)) {                                                                                              \
        return #name;                                                                                                  \
    }
    MAGCAL_FLAG_LIST(MAGCAL_FLAG_NAME_)
#undef MAGCAL_FLAG_NAME_
    return "MAGCAL_FLAG_UNKNOWN";
}

int magcal_reject_index(magcal_status_t status)
{
    const int s = (int)status;
    if (s <= (int)MAGCAL_REJ_B_NONFINITE && s >= (int)MAGCAL_REJ_LAST) {
        return (int)MAGCAL_REJ_B_NONFINITE - s;
    }
    return -1;
}
