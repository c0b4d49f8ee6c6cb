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

find_program(TEE_XVFB_RUN xvfb-run)

# tee_test(<name> SOURCE file LINKS ... [XVFB]): one Qt Test executable per test file. XVFB
# runs it under a virtual X server (VTK's offscreen rendering needs an X display; Qt itself
# uses the offscreen platform).
function(tee_test name)
  cmake_parse_arguments(T "XVFB" "SOURCE" "LINKS" ${ARGN})
  add_executable(${name} ${T_SOURCE})
  target_link_libraries(${name} PRIVATE Qt6::Test ${T_LINKS} tee_warnings)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests/common)
  set_target_properties(${name} PROPERTIES AUTOMOC ON)
  if(T_XVFB AND TEE_XVFB_RUN)
    add_test(NAME ${name} COMMAND ${TEE_XVFB_RUN} -a -s "-screen 0 1920x1080x24" $<TARGET_FILE:${name}>)
  else()
    add_test(NAME ${name} COMMAND ${name})
  endif()
  # Labels from the folder (core, app, ui, fuzz): the sanitizer preset runs `-L "core|app"`.
  file(RELATIVE_PATH rel ${PROJECT_SOURCE_DIR}/tests ${CMAKE_CURRENT_SOURCE_DIR})
  string(REGEX REPLACE "/.*" "" label "${rel}")
  # Each test keeps its own progress database (never the user's).
  set(env "TEE_RESOURCE_DIR=${PROJECT_SOURCE_DIR}/resources" "QT_QPA_PLATFORM=offscreen"
    "TEE_PROGRESS_DB=${CMAKE_CURRENT_BINARY_DIR}/${name}-progress.sqlite" ${TEE_TEST_ENVIRONMENT})
  # The timeout guards against hangs. Sanitizer builds run several times slower: test_cli took
  # 557-684 s of them on the 2-core development machine, whose speed varies up to 2x.
  if(TEE_SANITIZERS)
    set(timeout_s 2700)
  else()
    set(timeout_s 900)
  endif()
  set_tests_properties(${name} PROPERTIES
    ENVIRONMENT "${env}"
    LABELS "${label}"
    TIMEOUT ${timeout_s})
endfunction()
