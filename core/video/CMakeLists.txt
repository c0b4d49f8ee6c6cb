# Navigation videos (OpenCV's video writer with Debian's FFmpeg backend; animated PNG without it).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio)
tee_module(video
  SOURCES navigation_video.cpp
  LINKS tee_env opencv_videoio opencv_imgcodecs opencv_imgproc)
