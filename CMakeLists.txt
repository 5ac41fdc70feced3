cmake_minimum_required(VERSION 3.18...3.31)
project(snakesense VERSION 0.1.0 LANGUAGES C)

option(SS_BUILD_TESTS "Build the C core's tests (ctest)" OFF)

# Link-time optimisation lets the per-frame path inline across the core's files
# (measured: about 15% off a 20-module frame). Any C99 toolchain works without it.
include(CheckIPOSupported)
check_ipo_supported(RESULT SS_IPO_SUPPORTED OUTPUT SS_IPO_OUTPUT LANGUAGES C)
if(SS_IPO_SUPPORTED AND NOT CMAKE_BUILD_TYPE STREQUAL "Debug")
  set(CMAKE_INTERPROCEDURAL_OPTIMIZATION ON)
endif()
if(SS_BUILD_TESTS)
  enable_testing()
endif()
add_subdirectory(core)
if(SS_BUILD_TESTS)
  add_subdirectory(firmware/node)
endif()

# The Python extension, built by scikit-build-core (pip install .).
if(SKBUILD)
  enable_language(CXX)
  set(CMAKE_CXX_STANDARD 17)
  find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
  find_package(nanobind CONFIG REQUIRED)
  find_package(Threads REQUIRED)
  nanobind_add_module(_core NB_STATIC LTO src/snakesense/_core.cpp src/snakesense/_sensors.cpp
                    src/snakesense/_csv.cpp)
  # nanobind builds bindings with -Os; the CSV parser and formatter are loops over every cell of a
  # file (-Os made the formatter's digit loop a hardware division per pair of digits)
  set_source_files_properties(src/snakesense/_csv.cpp PROPERTIES COMPILE_OPTIONS "-O3")
  target_link_libraries(_core PRIVATE snakesense_core Threads::Threads)
  install(TARGETS _core LIBRARY DESTINATION snakesense)
endif()
