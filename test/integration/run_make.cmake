# SPDX-License-Identifier: Apache-2.0
# ctest script: build magcal with make/Makefile alone (no CMake involved in
# the library build), then a program against the archive, and run it.
#   -DSRC= -DWORK= -DMODE=host|host-double|cortex-m0plus -DVERSION= [-DCC=]
file(REMOVE_RECURSE ${WORK})
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}")
  endif()
  set(last_out "${out}" PARENT_SCOPE)
endfunction()
set(here ${CMAKE_CURRENT_LIST_DIR})
set(fw ${here}/firmware)
if(MODE STREQUAL "host" OR MODE STREQUAL "host-double")
  set(cppflags)
  set(makeargs)
  if(MODE STREQUAL "host-double")
    set(cppflags -DMAGCAL_CONFIG_HEADER=double_config.h -I${here}/override)
    list(JOIN cppflags " " joined)
    set(makeargs "CPPFLAGS=${joined}")
  endif()
  run(make -C ${SRC}/make O=${WORK} CC=${CC} WERROR=1 ${makeargs} -j2)
  run(${CC} -std=c99 -Wall -Werror ${cppflags} -I${SRC}/include -I${SRC}/config "-DCONSUMER_PACKAGE_VERSION=\"${VERSION}\""
      ${SRC}/test/consumer/project/main.c ${WORK}/libmagcal.a -lm -o ${WORK}/consumer)
  run(${WORK}/consumer)
  message(STATUS "${last_out}")
  # float64 filter: P alone is 18 x 18 doubles
  if(MODE STREQUAL "host-double" AND NOT last_out MATCHES "sizeof\\(magcal_filter_t\\) = [0-9][0-9][0-9][0-9]+")
    message(FATAL_ERROR "unexpected output of the float64 build")
  endif()
elseif(MODE STREQUAL "cortex-m0plus")
  set(cpu -mcpu=cortex-m0plus -mthumb -mfloat-abi=soft)
  string(REPLACE ";" " " cpus "${cpu}")
  run(make -C ${SRC}/make O=${WORK} CC=arm-none-eabi-gcc AR=arm-none-eabi-ar WERROR=1 "CFLAGS=${cpus} -O2" -j2)
  run(arm-none-eabi-gcc ${cpu} -O2 -std=c99 -Wall -Werror -I${SRC}/include -I${SRC}/config
      ${fw}/main.c ${fw}/app.c ${fw}/board.c ${WORK}/libmagcal.a -lm
      -nostartfiles --specs=nano.specs --specs=nosys.specs -L${fw} -Tmicrobit.ld -Wl,--gc-sections
      -o ${WORK}/firmware.elf)
  run(qemu-system-arm -M microbit -nographic -monitor none -serial none
      -semihosting-config enable=on,target=native -kernel ${WORK}/firmware.elf)
  message(STATUS "${last_out}")
  if(NOT last_out MATCHES "firmware: PASS")
    message(FATAL_ERROR "the firmware did not pass")
  endif()
else()
  message(FATAL_ERROR "MODE=${MODE}?")
endif()
