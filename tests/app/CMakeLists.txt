tee_test(test_cli SOURCE test_cli.cpp LINKS Qt6::Core Qt6::Gui)
target_compile_definitions(test_cli PRIVATE TEE_CLI_PATH="$<TARGET_FILE:tee-cli>")
add_dependencies(test_cli tee-cli)
