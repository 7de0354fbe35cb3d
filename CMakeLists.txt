cmake_minimum_required(VERSION 3.18)
project(frontier_seg VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(FRONTIER_SEG_BUILD_TESTS "Build the test suite" ON)
option(FRONTIER_SEG_BUILD_BENCH "Build bench/" ON)
option(FRONTIER_SEG_NATIVE "Tune for the build machine's CPU (-march=native)" OFF)

find_package(OpenMP REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio ximgproc)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(OPENBLAS REQUIRED IMPORTED_TARGET openblas)

set(FS_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wno-unused-parameter)

add_library(frontier_seg
  src/common/error.cpp
  src/common/threads.cpp
  src/io/atomic_file.cpp
  src/io/frame_source.cpp
  src/io/npy.cpp
  src/io/label_io.cpp
  src/superpixels/slic.cpp
  src/backbones/backbone.cpp
  src/backbones/color.cpp
  src/backbones/safetensors.cpp
  src/backbones/image_tensor.cpp
  src/backbones/mobilenetv2.cpp
  src/backbones/dinov2.cpp
  src/io/image_convert.cpp
  src/descriptors/pooling.cpp
  src/descriptors/region_descriptor.cpp
  src/clustering/kmeans.cpp
  src/temporal/window.cpp
  src/temporal/segmenter.cpp
  src/temporal/run.cpp
  src/metrics/metrics.cpp
  src/metrics/ground_truth.cpp
  src/metrics/eval_job.cpp
  src/io/run_json.cpp
  src/viz/palette.cpp
  src/viz/report.cpp
  src/demo/synthetic.cpp
)
target_include_directories(frontier_seg
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_options(frontier_seg PRIVATE ${FS_WARNINGS})
if(FRONTIER_SEG_NATIVE)
  target_compile_options(frontier_seg PRIVATE -march=native)
endif()
target_link_libraries(frontier_seg
  PUBLIC ${OpenCV_LIBS}
  PRIVATE OpenMP::OpenMP_CXX PkgConfig::OPENBLAS nlohmann_json::nlohmann_json)
target_include_directories(frontier_seg SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})

add_executable(frontier-seg tools/frontier_seg.cpp tools/progress.cpp)
target_compile_options(frontier-seg PRIVATE ${FS_WARNINGS})
target_include_directories(frontier-seg PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(frontier-seg PRIVATE frontier_seg CLI11::CLI11 nlohmann_json::nlohmann_json)

if(FRONTIER_SEG_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FRONTIER_SEG_BUILD_BENCH)
  add_subdirectory(bench)
endif()

include(GNUInstallDirs)
install(TARGETS frontier_seg frontier-seg)
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
