# One fuzz target per reader (LLVMFuzzerTestOneInput), and the seed corpus writer.
#  - Normal builds: each target is linked with replay_main.cpp and a ctest entry replays the
#    seed corpus (written by the fuzz_seeds fixture) plus deterministic mutations.
#  - The fuzz preset (TEE_LIBFUZZER): the targets are libFuzzer binaries for long runs
#    (build-fuzz/tests/fuzz/fuzz_nifti -max_total_time=600 CORPUS); `fuzzers` builds them all.
add_library(tee_fuzz_target STATIC fuzz_target.cpp)
target_link_libraries(tee_fuzz_target PUBLIC tee_common PRIVATE tee_warnings)

add_executable(fuzz-seeds fuzz_seeds.cpp)
target_link_libraries(fuzz-seeds PRIVATE tee_anatomy tee_rl tee_curriculum tee_progress tee_warnings)
target_include_directories(fuzz-seeds PRIVATE ${PROJECT_SOURCE_DIR}/tests/common)

set(TEE_FUZZ_CORPUS ${CMAKE_CURRENT_BINARY_DIR}/corpus)
add_test(NAME fuzz_seeds COMMAND fuzz-seeds ${TEE_FUZZ_CORPUS})
set_tests_properties(fuzz_seeds PROPERTIES FIXTURES_SETUP fuzz_corpus LABELS fuzz
  ENVIRONMENT "TEE_RESOURCE_DIR=${PROJECT_SOURCE_DIR}/resources;${TEE_TEST_ENVIRONMENT}")

add_custom_target(fuzzers)
add_dependencies(fuzzers fuzz-seeds)

# tee_fuzz(<reader> MUTATIONS n LINKS ...)
function(tee_fuzz reader)
  cmake_parse_arguments(F "" "MUTATIONS" "LINKS" ${ARGN})
  set(name fuzz_${reader})
  if(TEE_LIBFUZZER)
    add_executable(${name} ${name}.cpp)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${name} ${name}.cpp replay_main.cpp)
  endif()
  target_link_libraries(${name} PRIVATE tee_fuzz_target ${F_LINKS} tee_warnings)
  add_dependencies(fuzzers ${name})
  if(NOT TEE_LIBFUZZER)
    # Inputs of earlier findings (tests/fuzz/regressions/<reader>/) are replayed too.
    set(regressions "")
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${reader})
      set(regressions ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${reader})
    endif()
    add_test(NAME ${name} COMMAND ${name} --mutations ${F_MUTATIONS} ${TEE_FUZZ_CORPUS}/${reader} ${regressions})
    set(env "TEE_RESOURCE_DIR=${PROJECT_SOURCE_DIR}/resources" ${TEE_TEST_ENVIRONMENT})
    set_tests_properties(${name} PROPERTIES FIXTURES_REQUIRED fuzz_corpus LABELS fuzz TIMEOUT 600
      ENVIRONMENT "${env}" WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  endif()
endfunction()

tee_fuzz(nifti MUTATIONS 3000 LINKS tee_anatomy)
tee_fuzz(landmarks MUTATIONS 3000 LINKS tee_anatomy)
tee_fuzz(tissues MUTATIONS 3000 LINKS tee_anatomy)
tee_fuzz(views MUTATIONS 3000 LINKS tee_views)
tee_fuzz(run_config MUTATIONS 3000 LINKS tee_rl)
tee_fuzz(model MUTATIONS 3000 LINKS tee_rl ZLIB::ZLIB)
tee_fuzz(replay MUTATIONS 3000 LINKS tee_rl_data)
tee_fuzz(class_map MUTATIONS 3000 LINKS tee_anatomy)
tee_fuzz(dicom MUTATIONS 3000 LINKS tee_anatomy)
tee_fuzz(curriculum MUTATIONS 3000 LINKS tee_curriculum)
tee_fuzz(goals MUTATIONS 3000 LINKS tee_curriculum)
tee_fuzz(goal_image MUTATIONS 3000 LINKS tee_curriculum)
tee_fuzz(progress_db MUTATIONS 3000 LINKS tee_progress)
