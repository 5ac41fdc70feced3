# The node firmware (firmware/node) for the AT90CAN128 with gcc-avr and avr-libc:
#   cmake -S embedded/avr -B build/embedded/avr -G Ninja -DCMAKE_TOOLCHAIN_FILE=$PWD/embedded/cmake/avr.cmake
#   cmake --build build/embedded/avr
# Built at -Os (the AVR norm) with the bare-metal port firmware/node/ports/at90can128. embedded/report.py
# reads the linker map for its flash and RAM. docs/embedded.md.
cmake_minimum_required(VERSION 3.18...3.31)
project(snakesense_node_avr LANGUAGES C)

if(NOT CMAKE_SYSTEM_PROCESSOR STREQUAL "avr")
  message(FATAL_ERROR "embedded/avr: configure with -DCMAKE_TOOLCHAIN_FILE=<absolute path of the repository>/embedded/cmake/avr.cmake")
endif()
get_filename_component(SS_REPO "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)

add_executable(node_at90can128
  "${SS_REPO}/firmware/node/ports/at90can128/node_at90can128.c"
  "${SS_REPO}/firmware/node/src/node.c"
  "${SS_REPO}/core/src/ss_wt901.c"
  "${SS_REPO}/core/src/ss_can.c")
set_target_properties(node_at90can128 PROPERTIES SUFFIX ".elf" C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_include_directories(node_at90can128 PRIVATE "${SS_REPO}/firmware/node/include" "${SS_REPO}/core/include")
target_compile_definitions(node_at90can128 PRIVATE F_CPU=16000000UL)
target_compile_options(node_at90can128 PRIVATE -Os -Wall -Wextra -Wpedantic -Wshadow)
target_link_options(node_at90can128 PRIVATE "-Wl,-Map=${CMAKE_CURRENT_BINARY_DIR}/node_at90can128.map")
