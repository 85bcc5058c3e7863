# SPDX-License-Identifier: Apache-2.0
# ctest script: the firmware project (firmware/) as a team would build it:
# its own toolchain file, magcal from FetchContent (the source tree under
# test with FETCHCONTENT_SOURCE_DIR_MAGCAL, or with FETCH=git a clone of its
# repository by file:// URL at HEAD), built and run on QEMU.
# Checks: the image passes (firmware/main.c asserts the estimate against the
# simulated truth), magcal built only its libraries (no host_sim, tests or
# install rules in a sub-build), and on soft-float targets libm was linked
# through magcal's target (sqrtf in the image; the toolchain file adds no -lm).
#   -DSRC= -DWORK= -DCPU=cortex-m4f|cortex-m0plus -DGENERATOR= [-DFETCH=git]
file(REMOVE_RECURSE ${WORK} ${WORK}-nolibm)
set(fw ${CMAKE_CURRENT_LIST_DIR}/firmware)
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}")
  endif()
  set(last_out "${out}" PARENT_SCOPE)
endfunction()
if(CPU STREQUAL "cortex-m4f")
  set(board mps2.ld)
  set(machine mps2-an386)
else()
  set(board microbit.ld)
  set(machine microbit)
endif()
if(FETCH STREQUAL "git")
  # Clone the repository by URL at its current commit, as a team pulling a
  # release would (the committed tree, not the work tree's changes).
  run(git -C ${SRC} rev-parse HEAD)
  string(STRIP "${last_out}" commit)
  set(fetch -DMAGCAL_GIT_URL=file://${SRC} -DMAGCAL_GIT_TAG=${commit})
else()
  set(fetch -DFETCHCONTENT_SOURCE_DIR_MAGCAL=${SRC})
endif()
run(${CMAKE_COMMAND} -S ${fw} -B ${WORK} -G ${GENERATOR} -DCMAKE_BUILD_TYPE=Release
    -DCMAKE_TOOLCHAIN_FILE=${fw}/toolchain-${CPU}.cmake -DBOARD_LDSCRIPT=${board} ${fetch})
run(${CMAKE_COMMAND} --build ${WORK} -j2)
# drop-in: only the flight libraries
run(${CMAKE_COMMAND} --build ${WORK} --target help)
if(last_out MATCHES "host_sim|test_|bench|install")
  message(FATAL_ERROR "magcal as a sub-project made more than its libraries:\n${last_out}")
endif()
if(EXISTS ${WORK}/_deps/magcal-build/magcalConfig.cmake)
  message(FATAL_ERROR "magcal as a sub-project generated its install package")
endif()
if(CPU STREQUAL "cortex-m0plus")
  run(arm-none-eabi-nm ${WORK}/firmware.elf)
  if(NOT last_out MATCHES " T sqrtf")
    message(FATAL_ERROR "no sqrtf from libm in the soft-float image")
  endif()
  # The control: without libm the same link fails as the issue describes,
  # so the success above is the detection's doing.
  if(NOT FETCH STREQUAL "git")
    run(${CMAKE_COMMAND} -S ${fw} -B ${WORK}-nolibm -G ${GENERATOR} -DCMAKE_BUILD_TYPE=Release
        -DCMAKE_TOOLCHAIN_FILE=${fw}/toolchain-${CPU}.cmake -DBOARD_LDSCRIPT=${board} ${fetch} -DMAGCAL_LINK_LIBM=OFF)
    execute_process(COMMAND ${CMAKE_COMMAND} --build ${WORK}-nolibm -j2 RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
    if(rc EQUAL 0 OR NOT out MATCHES "undefined reference to `sqrtf'")
      message(FATAL_ERROR "with MAGCAL_LINK_LIBM=OFF the M0+ link did not fail on sqrtf (rc ${rc}):\n${out}")
    endif()
    message(STATUS "control: MAGCAL_LINK_LIBM=OFF fails with undefined reference to sqrtf, as it must")
  endif()
endif()
run(qemu-system-arm -M ${machine} -nographic -monitor none -serial none
    -semihosting-config enable=on,target=native -kernel ${WORK}/firmware.elf)
message(STATUS "${last_out}")
if(NOT last_out MATCHES "firmware: PASS")
  message(FATAL_ERROR "the firmware did not pass")
endif()
