tee_test(test_phantom SOURCE test_phantom.cpp LINKS tee_anatomy)
tee_test(test_nifti SOURCE test_nifti.cpp LINKS tee_anatomy)
tee_test(test_segmentation_import SOURCE test_segmentation_import.cpp LINKS tee_anatomy)
tee_test(test_cardiac_cycle SOURCE test_cardiac_cycle.cpp LINKS tee_anatomy)
