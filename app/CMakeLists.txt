add_library(tee_cli_args STATIC cli_args.cpp)
target_link_libraries(tee_cli_args PUBLIC tee_common PRIVATE tee_warnings)
target_include_directories(tee_cli_args PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

add_executable(tee-cli tee_cli.cpp cli_goals.cpp cli_report.cpp)
target_link_libraries(tee-cli PRIVATE tee_cli_args tee_usim tee_views tee_rl tee_eval tee_report tee_video tee_warnings)

if(TEE_BUILD_UI)
  add_executable(tee-trainer tee_trainer.cpp)
  target_link_libraries(tee-trainer PRIVATE tee_ui tee_warnings)
endif()
