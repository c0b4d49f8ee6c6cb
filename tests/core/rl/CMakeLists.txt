tee_test(test_replay SOURCE test_replay.cpp LINKS tee_rl_data)
tee_test(test_crl SOURCE test_crl.cpp LINKS tee_rl)
tee_test(test_trainer SOURCE test_trainer.cpp LINKS tee_rl)
tee_test(test_learning SOURCE test_learning.cpp LINKS tee_rl)
