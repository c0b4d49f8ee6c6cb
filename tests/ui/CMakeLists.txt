tee_test(test_trainer_window SOURCE test_trainer_window.cpp LINKS tee_ui XVFB)
tee_test(test_curriculum SOURCE test_curriculum.cpp LINKS tee_ui XVFB)
tee_test(test_monkey SOURCE test_monkey.cpp LINKS tee_ui XVFB)
tee_test(test_kill_export SOURCE test_kill_export.cpp LINKS tee_ui)
# The monkey checks that the window repaints within 2 s: it gets the machine to itself.
set_tests_properties(test_monkey PROPERTIES RUN_SERIAL TRUE)
