tee_test(test_trainer_window SOURCE test_trainer_window.cpp LINKS tee_ui XVFB)
tee_test(test_trainer_cine SOURCE test_trainer_cine.cpp LINKS tee_ui XVFB)
tee_test(test_trainer_imaging SOURCE test_trainer_imaging.cpp LINKS tee_ui XVFB)
tee_test(test_curriculum SOURCE test_curriculum.cpp LINKS tee_ui XVFB)
tee_test(test_monkey SOURCE test_monkey.cpp LINKS tee_ui XVFB)
# The controller needs no display: the window's state, driven directly.
tee_test(test_trainer_controller SOURCE test_trainer_controller.cpp LINKS tee_trainer_controller)
tee_test(test_kill_export SOURCE test_kill_export.cpp LINKS tee_ui)
# The monkey checks that the window repaints within 2 s: it gets the machine to itself.
set_tests_properties(test_monkey PROPERTIES RUN_SERIAL TRUE)
# The first minute with real input events: the real tee-trainer on its own Xvfb, driven by
# xdotool. It gets the machine to itself (it checks that guidance shows within 2 s of a pick).
find_package(X11 REQUIRED)
tee_test(test_real_input SOURCE test_real_input.cpp LINKS tee_common tee_usim Qt6::Gui X11::X11)
target_compile_definitions(test_real_input PRIVATE TEE_TRAINER_EXE="$<TARGET_FILE:tee-trainer>")
add_dependencies(test_real_input tee-trainer)
set_tests_properties(test_real_input PROPERTIES RUN_SERIAL TRUE)
