tee_test(test_simulator SOURCE test_simulator.cpp LINKS tee_usim)
