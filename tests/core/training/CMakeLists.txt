tee_test(test_training SOURCE test_training.cpp LINKS tee_training tee_env)
