# SPDX-License-Identifier: Apache-2.0
# host_sim/common: what every host_sim command shares (library hostsim_common):
# time (hs_time.h), vectors (hs_vec.h), JSON read/write (hs_json.h), messages
# and error strings (hs_text.h), printf's number text at a fraction of its
# cost for the large CSV files (hs_fmt.h). It depends on no other host_sim folder.
# POSIX threads for the commands that use both cores (the replay's passes,
# host_sim/replay/hs_replay_run.c): linked here so every user gets them.
find_package(Threads REQUIRED)
add_library(hostsim_common STATIC hs_time.c hs_json.c hs_text.c hs_fmt.c)
target_include_directories(hostsim_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hostsim_common PUBLIC m Threads::Threads PRIVATE magcal_host_flags)
