cmake_minimum_required(VERSION 3.25)
# C is enabled because Debian's VTK config looks for MPI::MPI_C.
project(tee_trainer VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  # CCACHE_BASEDIR makes paths relative, so a fresh clone elsewhere (CI) reuses the cache.
  # CCACHE_NOHASHDIR: the sanitizer presets compile with -g1, and ccache would otherwise key
  # those objects by the build folder, so that no fresh clone could reuse them.
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${CMAKE_SOURCE_DIR} CCACHE_NOHASHDIR=1 ${CCACHE_PROGRAM})
  set(CMAKE_C_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${CMAKE_SOURCE_DIR} CCACHE_NOHASHDIR=1 ${CCACHE_PROGRAM})
endif()

# The sanitizer and fuzzing presets (CMakePresets.json) build the core, the CLI and their tests
# only: the trainer window links VTK's rendering and the GL stack, which are not instrumented.
option(TEE_BUILD_UI "Build the trainer window, its tests and the package" ON)
# The fuzz preset: libFuzzer entry points for every reader (tests/fuzz), built with clang.
# Set by the asan and fuzz presets: the tests run with the sanitizer options and suppressions of
# tests/sanitizers/.
option(TEE_SANITIZERS "The build is instrumented with ASan + UBSan" OFF)
option(TEE_LIBFUZZER "Link the fuzz targets with libFuzzer's main (-fsanitize=fuzzer)" OFF)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(TeeHelpers)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(embree 3 REQUIRED)
# GDCM: DICOM CT series (anatomy only).
find_package(GDCM 3 REQUIRED)
find_package(VTK 9 REQUIRED COMPONENTS
  CommonCore CommonDataModel CommonExecutionModel CommonTransforms
  FiltersCore FiltersGeneral FiltersModeling ImagingCore ImagingGeneral IOImage
  # Rendering: for the UI's 3D view only (core never links these).
  RenderingCore RenderingOpenGL2 FiltersSources)
find_package(Qt6 6.4 REQUIRED COMPONENTS Core Gui Test)
# libtorch: linked only by core/rl (its imported targets must be visible to the tests too).
find_package(Torch REQUIRED)

set(TEE_TEST_ENVIRONMENT "")
if(TEE_SANITIZERS)
  set(san ${CMAKE_CURRENT_SOURCE_DIR}/tests/sanitizers)
  set(TEE_TEST_ENVIRONMENT
    "ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=0"
    "LSAN_OPTIONS=suppressions=${san}/lsan.supp:print_suppressions=0"
    "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:suppressions=${san}/ubsan.supp"
    # Instrumented code runs several times slower: Qt Test's 5-minute limit per test function is too short.
    "QTEST_FUNCTION_TIMEOUT=1800000")
endif()

# Where the app finds resources/ when run from the build tree.
set(TEE_SOURCE_RESOURCE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/resources")

enable_testing()

add_subdirectory(core)
if(TEE_BUILD_UI)
  add_subdirectory(ui)
endif()
add_subdirectory(app)
add_subdirectory(tests)

if(TEE_BUILD_UI)
  include(TeePackaging)
endif()
