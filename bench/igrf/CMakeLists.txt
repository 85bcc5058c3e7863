# SPDX-License-Identifier: Apache-2.0
# IGRF-14 truncation benchmark (prints figures; not a test).
add_executable(bench_igrf_truncation bench_igrf_truncation.c)
target_link_libraries(bench_igrf_truncation PRIVATE magcal_igrf_f64 magcal_host_flags)
