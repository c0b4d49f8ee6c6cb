tee_test(test_trainer_window SOURCE test_trainer_window.cpp LINKS tee_ui XVFB)
tee_test(test_monkey SOURCE test_monkey.cpp LINKS tee_ui XVFB)
