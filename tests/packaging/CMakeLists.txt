# The Debian package: built with CPack, unpacked into a staging directory and checked.
add_test(NAME package_layout COMMAND bash ${PROJECT_SOURCE_DIR}/packaging/check-package.sh ${PROJECT_BINARY_DIR})
set_tests_properties(package_layout PROPERTIES TIMEOUT 300)
