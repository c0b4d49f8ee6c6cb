tee_test(test_progress_db SOURCE test_progress_db.cpp LINKS tee_progress)
