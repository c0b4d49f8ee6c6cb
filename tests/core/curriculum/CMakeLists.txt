tee_test(test_trainee SOURCE test_trainee.cpp LINKS tee_curriculum tee_env)
