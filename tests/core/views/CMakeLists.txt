tee_test(test_planner SOURCE test_planner.cpp LINKS tee_views)
