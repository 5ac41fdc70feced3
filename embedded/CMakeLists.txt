# The core on a Cortex-M4F: cross build, target tests, feature images, benchmark, HIL firmware.
#   cmake -S embedded -B build/embedded/arm -G Ninja -DCMAKE_TOOLCHAIN_FILE=$PWD/embedded/cmake/arm-none-eabi.cmake
#   cmake --build build/embedded/arm
# `make embedded` does this, builds the node firmware (embedded/avr) and runs embedded/report.py.
# What each image is for and how it runs: docs/embedded.md.
cmake_minimum_required(VERSION 3.18...3.31)
project(snakesense_embedded LANGUAGES C)

if(NOT CMAKE_SYSTEM_PROCESSOR STREQUAL "arm" OR NOT CMAKE_C_COMPILER_ID STREQUAL "GNU")
  message(FATAL_ERROR "embedded/: configure with -DCMAKE_TOOLCHAIN_FILE=<absolute path of the repository>/embedded/cmake/arm-none-eabi.cmake")
endif()

get_filename_component(SS_REPO "${CMAKE_CURRENT_SOURCE_DIR}/.." ABSOLUTE)
set(SS_TARGET_DIR "${CMAKE_CURRENT_SOURCE_DIR}/target")
find_package(Python3 3.11 COMPONENTS Interpreter REQUIRED)

# Every source of the core, so that a new module (core/src/ss_chain.c, ...) is built here too.
file(GLOB SS_CORE_SOURCES CONFIGURE_DEPENDS "${SS_REPO}/core/src/*.c")
list(SORT SS_CORE_SOURCES)

set(SS_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)

# The core in one precision (float: -DSS_USE_FLOAT, the FPU; double: software) and one -O level.
# -fno-math-errno: the core never reads errno, and without it sqrtf is VSQRT.F32 plus a call into
# newlib's errno-setting sqrtf for negative arguments (pulling newlib's reentrancy data into RAM).
# MAX_MODULES m: built for robots of at most m modules (SS_MAX_MODULES; default 64), named ..._max<m>.
function(ss_core_variant precision opt)
  cmake_parse_arguments(V "" "MAX_MODULES" "" ${ARGN})
  set(lib ss_core_${precision}_${opt})
  if(V_MAX_MODULES)
    set(lib ${lib}_max${V_MAX_MODULES})
  endif()
  add_library(${lib} STATIC ${SS_CORE_SOURCES})
  if(V_MAX_MODULES)
    target_compile_definitions(${lib} PUBLIC SS_MAX_MODULES=${V_MAX_MODULES})
  endif()
  target_include_directories(${lib} PUBLIC "${SS_REPO}/core/include")
  set_target_properties(${lib} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  target_compile_options(${lib} PRIVATE -${opt} -fno-math-errno ${SS_WARNINGS})
  if(precision STREQUAL "float")
    target_compile_definitions(${lib} PUBLIC SS_USE_FLOAT)
    # a float promoted to double is a software routine on this FPU
    target_compile_options(${lib} PRIVATE -Wdouble-promotion)
  endif()
endfunction()

# The start-up's copy and clear loops stay loops: as memcpy/memset calls they would bring libc
# code into every image that the feature images would then count as the feature's.
set_source_files_properties("${SS_TARGET_DIR}/startup.c" PROPERTIES COMPILE_OPTIONS -fno-tree-loop-distribute-patterns)

# A program for one machine (stm32f405: QEMU netduinoplus2; mps2-an386) on one core variant,
# linked against newlib-nano without stdio. STDIO: the test programs, linked against full newlib
# (its printf and scanf have %zu and %lf, which nano's lack) with stdio, files and heap through
# semihosting (librdimon). CORE: another core library than ss_core_<precision>_<opt>.
function(ss_target_program name machine precision opt)
  cmake_parse_arguments(P "STDIO" "CORE" "SOURCES;DEFINES;INCLUDES" ${ARGN})
  if(NOT P_CORE)
    set(P_CORE ss_core_${precision}_${opt})
  endif()
  add_executable(${name} ${P_SOURCES} "${SS_TARGET_DIR}/startup.c")
  set_target_properties(${name} PROPERTIES SUFFIX ".elf" C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  target_include_directories(${name} PRIVATE "${SS_TARGET_DIR}" ${P_INCLUDES})
  target_compile_options(${name} PRIVATE -${opt} -Wall -Wextra)
  target_compile_definitions(${name} PRIVATE ${P_DEFINES})
  target_link_libraries(${name} PRIVATE ${P_CORE} m)
  target_link_options(${name} PRIVATE "-T${SS_TARGET_DIR}/${machine}.ld" "-L${SS_TARGET_DIR}"
                      "-Wl,-Map=${CMAKE_CURRENT_BINARY_DIR}/${name}.map")
  set_property(TARGET ${name} APPEND PROPERTY LINK_DEPENDS "${SS_TARGET_DIR}/${machine}.ld" "${SS_TARGET_DIR}/sections.ld")
  if(P_STDIO)
    target_compile_definitions(${name} PRIVATE SS_TARGET_NEWLIB_STDIO)
    target_link_options(${name} PRIVATE --specs=rdimon.specs)
  else()
    target_link_options(${name} PRIVATE --specs=nano.specs)
  endif()
endfunction()

# The link check: no heap, no stdio (and in a float build no software double) in what the core pulls in.
function(ss_link_check name precision)
  add_custom_command(TARGET ${name} POST_BUILD
    COMMAND ${CMAKE_COMMAND} -DNM=${CMAKE_NM} -DELF=$<TARGET_FILE:${name}> -DPRECISION=${precision}
            -P "${CMAKE_CURRENT_SOURCE_DIR}/cmake/link_check.cmake"
    VERBATIM)
endfunction()

# Is there a chain estimator? The benchmark then runs it too, and report.py fills the "chain" slot.
set(SS_CHAIN_SOURCE "${SS_REPO}/core/src/ss_chain.c")
if(EXISTS "${SS_CHAIN_SOURCE}")
  set(SS_HAVE_CHAIN 1)
else()
  set(SS_HAVE_CHAIN 0)
endif()
set(SS_BUILDS float_Os float_O2 double_Os double_O2)
foreach(build ${SS_BUILDS})
  string(REPLACE "_" ";" parts ${build})
  list(GET parts 0 precision)
  list(GET parts 1 opt)
  ss_core_variant(${precision} ${opt})

  # Feature images (flash and RAM per feature), linked against newlib-nano without stdio.
  foreach(feature baseline direct wt901 can)
    ss_target_program(size_${feature}_${build} stm32f405 ${precision} ${opt} SOURCES sizes/${feature}.c)
    ss_link_check(size_${feature}_${build} ${precision})
  endforeach()

  # The benchmark: ss_shape_from_euler on the embedded test cases (n = 4, 10, 20).
  set(cases_c "${CMAKE_CURRENT_BINARY_DIR}/bench_cases_${precision}.c")
  if(NOT TARGET bench_cases_${precision})
    set(SS_BENCH_CASES n4_yx n10_xy n20_yx)
    set(case_files)
    foreach(c ${SS_BENCH_CASES})
      list(APPEND case_files "${SS_REPO}/testdata/cases/${c}/robot.toml" "${SS_REPO}/testdata/cases/${c}/angles.csv")
    endforeach()
    add_custom_command(OUTPUT "${cases_c}"
      COMMAND Python3::Interpreter "${CMAKE_CURRENT_SOURCE_DIR}/tools/embed_cases.py" "${SS_REPO}/testdata" "${cases_c}" ${SS_BENCH_CASES}
      DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/tools/embed_cases.py" ${case_files}
      COMMENT "embedding testdata cases ${SS_BENCH_CASES} (${precision})" VERBATIM)
    add_custom_target(bench_cases_${precision} DEPENDS "${cases_c}")
  endif()
  ss_target_program(bench_${build} stm32f405 ${precision} ${opt}
    SOURCES bench/bench.c "${cases_c}" INCLUDES "${CMAKE_CURRENT_SOURCE_DIR}/bench")
  add_dependencies(bench_${build} bench_cases_${precision})
  if(SS_HAVE_CHAIN)
    target_compile_definitions(bench_${build} PRIVATE SS_HAVE_CHAIN)
  endif()
  ss_link_check(bench_${build} ${precision})

  # The HIL firmware, one per precision and -O level.
  ss_target_program(hil_firmware_${build} stm32f405 ${precision} ${opt}
    SOURCES hil/firmware.c DEFINES "SS_HIL_BUILD=\"snakesense ${precision} -${opt}\"")
  ss_link_check(hil_firmware_${build} ${precision})
endforeach()

# The float HIL firmware for robots of at most 8 modules: the RAM a shorter robot needs on a smaller
# MCU, and a firmware that refuses a longer robot (tests/test_validate_target_qemu.py).
ss_core_variant(float O2 MAX_MODULES 8)
ss_target_program(hil_firmware_float_O2_max8 stm32f405 float O2 CORE ss_core_float_O2_max8
  SOURCES hil/firmware.c DEFINES "SS_HIL_BUILD=\"snakesense float -O2, at most 8 modules\"")
ss_link_check(hil_firmware_float_O2_max8 float)

# The C core's own tests on the target (mps2-an386: 4 MB of RAM for the test programs, which load
# whole CSV files), reading testdata/ on the host through semihosting. Every core/tests/test_*.c
# is a program; the other .c files there are their shared helpers, linked into each (the linker
# drops what a program does not use). Double precision runs its tests at -O2 only: its libm
# comparisons take a minute in QEMU.
file(GLOB SS_TEST_PROGRAM_SOURCES CONFIGURE_DEPENDS "${SS_REPO}/core/tests/test_*.c")
file(GLOB SS_TEST_HELPER_SOURCES CONFIGURE_DEPENDS "${SS_REPO}/core/tests/*.c")
list(REMOVE_ITEM SS_TEST_HELPER_SOURCES ${SS_TEST_PROGRAM_SOURCES})
list(SORT SS_TEST_PROGRAM_SOURCES)
set(SS_TEST_PROGRAMS)
foreach(source ${SS_TEST_PROGRAM_SOURCES})
  get_filename_component(program "${source}" NAME_WE)
  list(APPEND SS_TEST_PROGRAMS ${program})
  foreach(build float_Os float_O2 double_O2)
    string(REPLACE "_" ";" parts ${build})
    list(GET parts 0 precision)
    list(GET parts 1 opt)
    ss_target_program(${program}_${build} mps2-an386 ${precision} ${opt} STDIO
      SOURCES "${source}" ${SS_TEST_HELPER_SOURCES}
      DEFINES "SS_TESTDATA_DIR=\"${SS_REPO}/testdata\"")
  endforeach()
endforeach()

list(JOIN SS_TEST_PROGRAMS "\", \"" test_programs)
file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/build_info.json"
  "{\"have_chain\": ${SS_HAVE_CHAIN}, \"compiler\": \"${CMAKE_C_COMPILER_VERSION}\", \"test_programs\": [\"${test_programs}\"]}\n")
