tee_module(usim
  SOURCES simulator.cpp simulator_config.cpp simulator_geometry.cpp simulator_echo.cpp psf_filter.cpp embree_scene.cpp
          speckle_field.cpp benchmark.cpp image_io.cpp beating_heart.cpp tissue_anchor.cpp measurements.cpp
  LINKS tee_probe tee_anatomy embree opencv_core opencv_imgproc opencv_imgcodecs)

# The echo model's per-sample loops (log compression) vectorise only when the compiler may
# assume that floating-point operations do not trap; the values computed are the same.
set_source_files_properties(simulator_echo.cpp PROPERTIES COMPILE_OPTIONS -fno-trapping-math)
