tee_module(usim
  SOURCES simulator.cpp psf_filter.cpp embree_scene.cpp speckle_field.cpp benchmark.cpp image_io.cpp
  LINKS tee_probe tee_anatomy embree opencv_core opencv_imgproc opencv_imgcodecs)
