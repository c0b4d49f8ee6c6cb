tee_module(probe
  SOURCES probe_state.cpp kinematics.cpp
  LINKS tee_anatomy)
