tee_test(test_kinematics SOURCE test_kinematics.cpp LINKS tee_probe)
