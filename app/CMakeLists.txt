add_library(tee_cli_args STATIC cli_args.cpp)
find_package(Qt6 6.4 REQUIRED COMPONENTS Core)
target_link_libraries(tee_cli_args PUBLIC tee_common PRIVATE Qt6::Core tee_warnings)
target_include_directories(tee_cli_args PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

# tee-cli: one file per subcommand (commands.h); tee_cli.cpp dispatches.
add_executable(tee-cli tee_cli.cpp cli_common.cpp cmd_simulate.cpp cmd_plan.cpp cmd_cohort.cpp cmd_train.cpp cmd_eval.cpp
  cmd_average.cpp cmd_bench.cpp cmd_navigate.cpp cmd_calibrate.cpp cmd_goals.cpp cmd_report.cpp cmd_expert.cpp)
target_link_libraries(tee-cli PRIVATE tee_cli_args tee_usim tee_views tee_rl tee_guidance tee_eval tee_report tee_video tee_warnings)

if(TEE_BUILD_UI)
  add_executable(tee-trainer tee_trainer.cpp)
  target_link_libraries(tee-trainer PRIVATE tee_ui tee_warnings)
endif()
