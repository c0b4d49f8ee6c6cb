tee_test(test_trainer_window SOURCE test_trainer_window.cpp LINKS tee_ui XVFB)
tee_test(test_monkey SOURCE test_monkey.cpp LINKS tee_ui XVFB)
tee_test(test_kill_export SOURCE test_kill_export.cpp LINKS tee_ui)
