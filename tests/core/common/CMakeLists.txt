tee_test(test_common SOURCE test_common.cpp LINKS tee_common)
