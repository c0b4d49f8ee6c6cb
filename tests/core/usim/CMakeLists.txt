tee_test(test_simulator SOURCE test_simulator.cpp LINKS tee_usim)
tee_test(test_beating_heart SOURCE test_beating_heart.cpp LINKS tee_usim tee_views)
tee_test(test_imaging SOURCE test_imaging.cpp LINKS tee_usim tee_views)
tee_test(test_measurements SOURCE test_measurements.cpp LINKS tee_usim tee_views)
