/* SPDX-License-Identifier: Apache-2.0 */
#ifndef CROSS_FW_MARKERS_H
#define CROSS_FW_MARKERS_H
/* Marker calls around the code whose instructions are counted. */
void cross_mark_begin(void);
void cross_mark_end(void);
#endif
