tee_test(test_planner SOURCE test_planner.cpp LINKS tee_views)
tee_test(test_guidelines SOURCE test_guidelines.cpp LINKS tee_views tee_usim)
tee_test(test_import_views SOURCE test_import_views.cpp LINKS tee_views tee_usim)
