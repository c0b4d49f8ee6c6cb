tee_test(test_report SOURCE test_report.cpp LINKS tee_report tee_curriculum)
