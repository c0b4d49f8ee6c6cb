tee_test(test_trainer_guidance SOURCE test_trainer_guidance.cpp LINKS tee_eval)
tee_test(test_eval SOURCE test_eval.cpp LINKS tee_eval tee_env)
tee_test(test_expert_table SOURCE test_expert_table.cpp LINKS tee_eval tee_env)
