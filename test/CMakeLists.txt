# SPDX-License-Identifier: Apache-2.0
# Each folder holds one group of tests and declares them with magcal_add_test.
foreach(group unit igrf attitude scenario reference replay batch q31 reliability soak consumer integration cross)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${group}/CMakeLists.txt)
    add_subdirectory(${group})
  endif()
endforeach()
