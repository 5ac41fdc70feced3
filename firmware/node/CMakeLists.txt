# snakesense node firmware: the portable core (node.c + the core's WT901 and CAN codecs),
# the host HAL and its tests. Standalone:  cmake -S firmware/node -B build/firmware
# or from the top-level CMakeLists.txt:   add_subdirectory(firmware/node)   (under SS_BUILD_TESTS)
cmake_minimum_required(VERSION 3.18...3.31)
project(snakesense_node VERSION 0.1.0 LANGUAGES C)

get_filename_component(SS_NODE_REPO_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
set(SS_NODE_CORE_DIR "${SS_NODE_REPO_DIR}/core")

set(SS_NODE_STANDALONE OFF)
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  set(SS_NODE_STANDALONE ON)
endif()
option(SS_SANITIZE "Build the C tests with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

function(ss_node_flags target)
  set_target_properties(${target} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)
  endif()
  if(SS_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
    target_link_options(${target} PUBLIC -fsanitize=address,undefined)
  endif()
endfunction()

# What goes onto the microcontroller: no heap, no stdio, no libm.
add_library(snakesense_node STATIC
  src/node.c
  ${SS_NODE_CORE_DIR}/src/ss_wt901.c
  ${SS_NODE_CORE_DIR}/src/ss_can.c)
target_include_directories(snakesense_node PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include ${SS_NODE_CORE_DIR}/include)
ss_node_flags(snakesense_node)

if(SS_NODE_STANDALONE OR SS_BUILD_TESTS)
  enable_testing()
  # The host port (ports/host) supplies the two HAL functions the node library calls.
  add_executable(test_node tests/test_node.c ports/host/node_hal_host.c)
  target_include_directories(test_node PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/ports/host)
  target_link_libraries(test_node PRIVATE snakesense_node)
  target_compile_definitions(test_node PRIVATE SS_TESTDATA_DIR="${SS_NODE_REPO_DIR}/testdata")
  ss_node_flags(test_node)
  add_test(NAME firmware_node COMMAND test_node)
endif()
