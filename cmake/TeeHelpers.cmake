# Small helpers shared by all modules.

add_library(tee_warnings INTERFACE)
target_compile_options(tee_warnings INTERFACE -Wall -Wextra -Wpedantic -Wno-unused-parameter -Wno-deprecated-enum-enum-conversion)

# tee_module(<name> SOURCES ... LINKS ...): one static library per core module.
function(tee_module name)
  cmake_parse_arguments(M "" "" "SOURCES;LINKS" ${ARGN})
  add_library(tee_${name} STATIC ${M_SOURCES})
  target_include_directories(tee_${name} PUBLIC ${PROJECT_SOURCE_DIR}/core)
  target_link_libraries(tee_${name} PUBLIC ${M_LINKS} PRIVATE tee_warnings)
endfunction()

# tee_test(<name> SOURCE file LINKS ...): one Qt Test executable per test file.
function(tee_test name)
  cmake_parse_arguments(T "" "SOURCE" "LINKS" ${ARGN})
  add_executable(${name} ${T_SOURCE})
  target_link_libraries(${name} PRIVATE Qt6::Test ${T_LINKS} tee_warnings)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests/common)
  set_target_properties(${name} PROPERTIES AUTOMOC ON)
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES
    ENVIRONMENT "TEE_RESOURCE_DIR=${PROJECT_SOURCE_DIR}/resources;QT_QPA_PLATFORM=offscreen"
    TIMEOUT 900)
endfunction()
