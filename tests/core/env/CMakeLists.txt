tee_test(test_env SOURCE test_env.cpp LINKS tee_env)
