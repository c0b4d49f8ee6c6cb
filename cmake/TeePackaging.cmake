# Install layout and the Debian package (CPack DEB).
#
#   bin/tee-trainer, bin/tee-cli
#   share/tee-trainer/resources/   found by the binaries as <exe>/../share/tee-trainer/resources
#   share/tee-trainer/models/      the shipped policies and their card, an explicit list
#                                  (TEE_SHIPPED_MODEL_FILES); nothing else of models/ and nothing
#                                  of results/ (research models, tables, curves) is installed
#   share/applications/org.teesim.TeeTrainer.desktop, share/icons/hicolor/{scalable,256x256}/apps/tee-trainer.{svg,png},
#   share/metainfo/org.teesim.TeeTrainer.metainfo.xml, share/doc/tee-trainer/README.md
#
# Build the package: cmake --build build --target package (or: cd build && cpack -G DEB).

include(GNUInstallDirs)

install(TARGETS tee-trainer tee-cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/resources/ DESTINATION ${CMAKE_INSTALL_DATADIR}/tee-trainer/resources)
# The default policy, the LAA cohort's, and their model card. packaging/check-package.sh checks
# that the package holds exactly these.
set(TEE_SHIPPED_MODEL_FILES crl-ba.teemodel crl-ba-laa.teemodel README.md)
foreach(f IN LISTS TEE_SHIPPED_MODEL_FILES)
  if(EXISTS ${PROJECT_SOURCE_DIR}/models/${f})
    install(FILES ${PROJECT_SOURCE_DIR}/models/${f} DESTINATION ${CMAKE_INSTALL_DATADIR}/tee-trainer/models)
  else()
    message(WARNING "models/${f} is missing: the package will lack it (the trainer then runs without guidance)")
  endif()
endforeach()
install(FILES ${PROJECT_SOURCE_DIR}/packaging/tee-trainer.desktop
        DESTINATION ${CMAKE_INSTALL_DATADIR}/applications RENAME org.teesim.TeeTrainer.desktop)
install(FILES ${PROJECT_SOURCE_DIR}/packaging/tee-trainer.svg
        DESTINATION ${CMAKE_INSTALL_DATADIR}/icons/hicolor/scalable/apps)
# The same icon rasterised (rsvg-convert -w 256 -h 256) for themes and toolkits without SVG.
install(FILES ${PROJECT_SOURCE_DIR}/packaging/tee-trainer-256.png
        DESTINATION ${CMAKE_INSTALL_DATADIR}/icons/hicolor/256x256/apps RENAME tee-trainer.png)
install(FILES ${PROJECT_SOURCE_DIR}/packaging/tee-trainer.metainfo.xml
        DESTINATION ${CMAKE_INSTALL_DATADIR}/metainfo RENAME org.teesim.TeeTrainer.metainfo.xml)
install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/tee-trainer)

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME tee-trainer)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_VENDOR "TEE trainer project")
set(CPACK_PACKAGE_CONTACT "TEE trainer maintainers <tee-trainer@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "Transesophageal echocardiography navigation trainer")
set(CPACK_PACKAGE_DESCRIPTION "A desktop trainer for TEE: steer a simulated probe to the standard heart \
views, with a 3D view of the anatomy and guidance from a goal-conditioned reinforcement-learning policy. \
tee-cli simulates, trains and evaluates headless.")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_HOMEPAGE "https://localhost/tee-trainer")
set(CPACK_DEBIAN_COMPRESSION_TYPE gzip)  # fast; the package is small
# Debian 12 runtime libraries (the -dev packages' runtime halves). libqt6gui6 carries the xcb
# platform plugin; VTK's offscreen 3D view needs an X display (Xvfb when headless).
set(CPACK_DEBIAN_PACKAGE_DEPENDS
    "libc6 (>= 2.36), libstdc++6 (>= 12), libgcc-s1, libqt6core6 (>= 6.4), libqt6gui6 (>= 6.4), libqt6widgets6 (>= 6.4), libqt6concurrent6 (>= 6.4), libqt6sql6 (>= 6.4), libqt6sql6-sqlite (>= 6.4), libvtk9.1, libgdcm3.0, libembree3-3, libtorch1.13, libopencv-core406, libopencv-imgproc406, libopencv-imgcodecs406, libopenblas0-openmp | libopenblas0, libgloo0, zlib1g, libgl1, libx11-6")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "libgl1-mesa-dri, xvfb, xauth")
include(CPack)
