# A trained model put to work in the evaluator and the calibration (above rl and eval).
tee_module(guidance SOURCES model_rows.cpp calibration_fit.cpp LINKS tee_rl tee_eval opencv_imgproc)
