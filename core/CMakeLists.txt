# The portable C99 core: one static library per precision, and its C tests.
set(SS_CORE_SOURCES
    src/ss_types.c
    src/ss_rotation.c
    src/ss_joint.c
    src/ss_shape.c
    src/ss_pipeline.c
    src/ss_chain.c
    src/ss_wt901.c
    src/ss_can.c)

function(ss_add_core target)
  add_library(${target} STATIC ${SS_CORE_SOURCES})
  target_include_directories(${target} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  set_target_properties(${target} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF
                                             POSITION_INDEPENDENT_CODE ON)
  if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)
    # sqrt without errno, and no floating-point traps assumed (the core reads neither errno nor
    # the exception flags): only so do the pipeline's loops vectorise, with AVX2 too, where GCC
    # cannot mask the kernels' selects as it can with AVX-512 (core/src/ss_pipeline.h).
    # Results are unchanged (core/tests checks the variants bit for bit); other compilers get
    # scalar loops.
    target_compile_options(${target} PRIVATE -fno-math-errno -fno-trapping-math)
    # No fused multiply-adds: the variants and the per-step functions round alike, whatever
    # -march or -std a build adds (GCC contracts in GNU C mode, Clang by default).
    target_compile_options(${target} PRIVATE -ffp-contract=off)
  endif()
  find_library(SS_LIBM m)
  if(SS_LIBM)
    target_link_libraries(${target} PUBLIC ${SS_LIBM})
  endif()
endfunction()

ss_add_core(snakesense_core)
ss_add_core(snakesense_core_float)
target_compile_definitions(snakesense_core_float PUBLIC SS_USE_FLOAT)

option(SS_SANITIZE "Build the C tests with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

if(SS_BUILD_TESTS)
  enable_testing()
  # The pipeline's variants differ only once vectorised: its test also runs against a core built
  # with optimisation whatever the build type (ctest: pipeline_optimised).
  ss_add_core(snakesense_core_optimised)
  target_compile_options(snakesense_core_optimised PRIVATE -O3)
  set_target_properties(snakesense_core_optimised PROPERTIES INTERPROCEDURAL_OPTIMIZATION OFF)
  if(SS_SANITIZE)
    foreach(lib snakesense_core snakesense_core_float snakesense_core_optimised)
      target_compile_options(${lib} PUBLIC -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
      target_link_options(${lib} PUBLIC -fsanitize=address,undefined)
    endforeach()
  endif()
  # ss_add_test(NAME CORE_LIBRARY SOURCES...): one C test program, registered with ctest as NAME.
  function(ss_add_test name lib)
    add_executable(test_${name} ${ARGN} tests/check.c)
    target_link_libraries(test_${name} PRIVATE ${lib})
    set_target_properties(test_${name} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
    if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
      target_compile_options(test_${name} PRIVATE -Wall -Wextra -Wpedantic -Wshadow)
    endif()
    target_compile_definitions(test_${name} PRIVATE SS_TESTDATA_DIR="${PROJECT_SOURCE_DIR}/testdata")
    add_test(NAME ${name} COMMAND test_${name})
  endfunction()
  # Both precisions of each: ctest names core, core_float, pipeline, pipeline_float, sensors,
  # sensors_float, chain, chain_float.
  foreach(precision "" _float)
    ss_add_test(core${precision} snakesense_core${precision} tests/test_core.c tests/vectors.c tests/buffers.c)
    # The block pipeline against the per-step functions, and its variants against each other.
    ss_add_test(pipeline${precision} snakesense_core${precision} tests/test_pipeline.c tests/buffers.c)
    # WT901 and CAN codecs.
    ss_add_test(sensors${precision} snakesense_core${precision} tests/test_sensors.c)
    # The chain estimator.
    ss_add_test(chain${precision} snakesense_core${precision} tests/test_chain.c)
  endforeach()
  ss_add_test(pipeline_optimised snakesense_core_optimised tests/test_pipeline.c tests/buffers.c)
endif()
