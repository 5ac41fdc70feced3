# The portable C99 core: one static library per precision, and its C tests.
set(SS_CORE_SOURCES
    src/ss_types.c
    src/ss_rotation.c
    src/ss_joint.c
    src/ss_shape.c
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
  if(SS_SANITIZE)
    foreach(lib snakesense_core snakesense_core_float)
      target_compile_options(${lib} PUBLIC -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
      target_link_options(${lib} PUBLIC -fsanitize=address,undefined)
    endforeach()
  endif()
  foreach(variant core core_float)
    add_executable(test_${variant} tests/test_core.c tests/vectors.c tests/check.c)
    target_link_libraries(test_${variant} PRIVATE snakesense_${variant})
    set_target_properties(test_${variant} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
    target_compile_definitions(test_${variant} PRIVATE SS_TESTDATA_DIR="${PROJECT_SOURCE_DIR}/testdata")
    add_test(NAME ${variant} COMMAND test_${variant})
  endforeach()
  # WT901 and CAN codecs (tests/test_sensors.c) and the chain estimator (tests/test_chain.c), both
  # precisions: ctest names sensors, sensors_float, chain, chain_float.
  foreach(suite sensors chain)
    foreach(variant core core_float)
      string(REPLACE "core" "${suite}" name ${variant})
      add_executable(test_${name} tests/test_${suite}.c tests/check.c)
      target_link_libraries(test_${name} PRIVATE snakesense_${variant})
      set_target_properties(test_${name} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
      if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
        target_compile_options(test_${name} PRIVATE -Wall -Wextra -Wpedantic -Wshadow)
      endif()
      target_compile_definitions(test_${name} PRIVATE SS_TESTDATA_DIR="${PROJECT_SOURCE_DIR}/testdata")
      add_test(NAME ${name} COMMAND test_${name})
    endforeach()
  endforeach()
endif()
