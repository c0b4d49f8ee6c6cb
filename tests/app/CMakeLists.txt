tee_test(test_cli SOURCE test_cli.cpp LINKS tee_progress tee_eval tee_rl Qt6::Core Qt6::Gui)
target_compile_definitions(test_cli PRIVATE TEE_CLI_PATH="$<TARGET_FILE:tee-cli>")
add_dependencies(test_cli tee-cli)

# The command line (Qt's parser, as in tee-trainer).
tee_test(test_cli_args SOURCE test_cli_args.cpp LINKS tee_cli_args Qt6::Core)

# Qt Network: a listener holds a port to test the master's "port in use" error.
find_package(Qt6 REQUIRED COMPONENTS Network)
tee_test(test_distributed SOURCE test_distributed.cpp LINKS tee_rl Qt6::Core Qt6::Network)
target_compile_definitions(test_distributed PRIVATE TEE_CLI_PATH="$<TARGET_FILE:tee-cli>")
add_dependencies(test_distributed tee-cli)

# The declared settings: JSON, validation, flags and usage agree for every field.
tee_test(test_settings SOURCE test_settings.cpp LINKS tee_eval tee_rl tee_cli_args Qt6::Core)
target_compile_definitions(test_settings PRIVATE TEE_CLI_PATH="$<TARGET_FILE:tee-cli>" TEE_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
add_dependencies(test_settings tee-cli)
