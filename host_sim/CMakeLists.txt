# SPDX-License-Identifier: Apache-2.0
# host_sim: the ground tool. It links the float64 flavour of the flight
# libraries (the host reference) and adds one static library per command.
add_executable(host_sim main.c)
target_link_libraries(host_sim PRIVATE magcal_host_flags)
foreach(part igrf scenario batch replay)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
    target_link_libraries(host_sim PRIVATE hostsim_${part})
    string(TOUPPER ${part} PART)
    target_compile_definitions(host_sim PRIVATE HOSTSIM_HAVE_${PART}=1)
  endif()
endforeach()
