tee_module(rl_data SOURCES replay_buffer.cpp LINKS tee_common)
# Replay checkpoints, model and checkpoint files carry a CRC-32 (zlib).
target_link_libraries(tee_rl_data PRIVATE ZLIB::ZLIB)

# What a model file says (its container and header: agent config, run description,
# calibration), without libtorch: the window, the CLI and the evaluator read it.
tee_module(model SOURCES agent_config.cpp model_file.cpp model_info.cpp LINKS tee_common tee_usim tee_eval)
target_link_libraries(tee_model PRIVATE ZLIB::ZLIB)

# The learning core: the only module that includes libtorch (few translation units).
tee_module(rl
  SOURCES agent.cpp train_config.cpp losses.cpp networks.cpp torch_state.cpp crl_agent.cpp learner_bench.cpp cpu_allocator.cpp distributed.cpp baselines.cpp trainer.cpp train_bench.cpp
  LINKS tee_rl_data tee_model tee_env opencv_imgcodecs ${TORCH_LIBRARIES})
target_compile_options(tee_rl PRIVATE -Wno-sign-compare)
# ATen's parallel_for is an OpenMP region compiled in the caller's translation unit.
find_package(OpenMP REQUIRED COMPONENTS CXX)
target_link_libraries(tee_rl PRIVATE OpenMP::OpenMP_CXX)
# c10d (TCPStore, ProcessGroupGloo) is part of Debian's libtorch; Gloo's headers and library
# come from libgloo-dev.
target_compile_definitions(tee_rl PRIVATE USE_C10D_GLOO USE_DISTRIBUTED)
find_library(TEE_GLOO_LIBRARY gloo REQUIRED)
target_link_libraries(tee_rl PRIVATE ZLIB::ZLIB)
target_link_libraries(tee_rl PRIVATE ${TEE_GLOO_LIBRARY})
if(TEE_LIBFUZZER)
  # libtorch 1.13's headers do not compile under clang 14 in C++20 mode (std::vector of an
  # incomplete c10::IValue): the fuzz preset builds this module as C++17.
  set_target_properties(tee_rl PROPERTIES CXX_STANDARD 17)
endif()
