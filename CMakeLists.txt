cmake_minimum_required(VERSION 3.18)
project(frontier_seg VERSION 0.1.0 LANGUAGES C CXX)
include(GNUInstallDirs)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(BUILD_SHARED_LIBS "Build libfrontier_seg as a shared library" ON)
option(FRONTIER_SEG_BUILD_TESTS "Build the test suite" ON)
option(FRONTIER_SEG_BUILD_BENCH "Build bench/" ON)
option(FRONTIER_SEG_NATIVE "Tune for the build machine's CPU (-march=native)" OFF)
option(FRONTIER_SEG_SANITIZE "Build everything with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(FRONTIER_SEG_FUZZ "Build the libFuzzer targets in fuzz/ (needs clang)" OFF)

if(FRONTIER_SEG_SANITIZE OR FRONTIER_SEG_FUZZ)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(FRONTIER_SEG_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
  add_compile_definitions(FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION)  # caps decompressed chunk sizes
endif()

# A fresh machine has none of the dependencies: name the missing one and the command that installs
# them all, instead of CMake's generic "could not find a package configuration file".
set(FS_SETUP_HINT "run `sudo bash scripts/setup.sh` (it installs every Debian package Frontier-Seg needs), then configure again")
macro(fs_require name)
  find_package(${name} ${ARGN} QUIET)
  if(NOT ${name}_FOUND)
    message(FATAL_ERROR "${name} not found: ${FS_SETUP_HINT}")
  endif()
endmacro()
fs_require(OpenMP)
fs_require(OpenCV 4 COMPONENTS core imgproc imgcodecs videoio ximgproc)
fs_require(nlohmann_json 3)
fs_require(CLI11)
fs_require(PNG)
fs_require(JPEG)
fs_require(dnnl)
fs_require(PkgConfig)
# Bags: MCAP chunks (zstd, lz4 frames), ROS 1 chunks (bz2, lz4), rosbag2 sqlite3, CRC-32 (zlib).
pkg_check_modules(FS_BAGLIBS QUIET IMPORTED_TARGET libzstd liblz4 sqlite3 zlib)
if(NOT FS_BAGLIBS_FOUND)
  message(FATAL_ERROR "libzstd, liblz4, sqlite3 or zlib (pkg-config) not found: ${FS_SETUP_HINT}")
endif()
fs_require(BZip2)
# PNG frames inflated whole by libdeflate (src/io/png_direct.hpp).
pkg_check_modules(FS_DEFLATE QUIET IMPORTED_TARGET libdeflate)
if(NOT FS_DEFLATE_FOUND)
  message(FATAL_ERROR "libdeflate (pkg-config) not found: ${FS_SETUP_HINT}")
endif()
# Video files: FFmpeg's libraries directly, for a frame-exact seek (src/io/video_source.hpp).
pkg_check_modules(FS_AVLIBS QUIET IMPORTED_TARGET libavformat libavcodec libswscale libavutil)
if(NOT FS_AVLIBS_FOUND)
  message(FATAL_ERROR "libavformat, libavcodec, libswscale or libavutil (pkg-config) not found: ${FS_SETUP_HINT}")
endif()
# MPI (OpenMPI from libopenmpi-dev): `mpirun -np N frontier-seg segment ...` shards the windows.
# Without it the build runs one process, as before.
option(FRONTIER_SEG_MPI "Build with MPI when it is found" ON)
if(FRONTIER_SEG_MPI)
  find_package(MPI COMPONENTS C)
endif()
# OpenBLAS built on OpenMP shares libgomp's thread pool with our own parallel loops. The default
# pthread build keeps its own threads, which fight libgomp's spinning workers for the cores and
# made sgemm-heavy stages 1.5-8x slower here. Link the OpenMP build explicitly and find it at run
# time through RPATH, whatever Debian's libopenblas.so.0 alternative points at.
set(FS_OPENBLAS_OMP_DIR /usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/openblas-openmp)
find_library(FS_OPENBLAS_OPENMP openblas PATHS ${FS_OPENBLAS_OMP_DIR} NO_DEFAULT_PATH)
if(FS_OPENBLAS_OPENMP)
  add_library(fs_blas INTERFACE)
  target_include_directories(fs_blas SYSTEM INTERFACE /usr/include/${CMAKE_LIBRARY_ARCHITECTURE}/openblas-openmp)
  target_link_libraries(fs_blas INTERFACE ${FS_OPENBLAS_OPENMP})
  list(APPEND CMAKE_BUILD_RPATH ${FS_OPENBLAS_OMP_DIR})
  set(FS_EXTRA_RPATH ${FS_OPENBLAS_OMP_DIR})
else()
  message(WARNING "OpenBLAS (OpenMP build) not found: using the pthread build, which oversubscribes the cores; "
                  "install libopenblas-openmp-dev (scripts/setup.sh does)")
  pkg_check_modules(OPENBLAS REQUIRED IMPORTED_TARGET openblas)
  add_library(fs_blas INTERFACE)
  target_link_libraries(fs_blas INTERFACE PkgConfig::OPENBLAS)
  set(FS_EXTRA_RPATH "")
endif()
set(CMAKE_INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR};${FS_EXTRA_RPATH}")

set(FS_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wno-unused-parameter)

add_library(frontier_seg
  src/common/error.cpp
  src/common/threads.cpp
  src/common/stage_worker.cpp
  src/common/memory.cpp
  src/io/atomic_file.cpp
  src/io/frame_source.cpp
  src/io/walk.cpp
  src/io/npy.cpp
  src/io/label_io.cpp
  src/io/image_codec.cpp
  src/io/modules.cpp
  src/io/indexed_png.cpp
  src/io/png_direct.cpp
  src/io/bag/bytes.cpp
  src/io/bag/ros_image.cpp
  src/io/bag/bag_reader.cpp
  src/io/bag/mcap.cpp
  src/io/bag/rosbag1.cpp
  src/io/bag/rosbag2_sqlite.cpp
  src/io/bag/bag_source.cpp
  src/io/bag/label_bag.cpp
  src/superpixels/slic.cpp
  src/superpixels/lab8.cpp
  src/superpixels/fast_slico.cpp
  src/backbones/backbone.cpp
  src/backbones/color.cpp
  src/backbones/safetensors.cpp
  src/backbones/image_tensor.cpp
  src/backbones/mobilenetv2.cpp
  src/backbones/vec_math.cpp
  src/backbones/onednn.cpp
  src/backbones/attention.cpp
  src/backbones/dinov2.cpp
  src/io/image_convert.cpp
  src/descriptors/pooling.cpp
  src/descriptors/region_descriptor.cpp
  src/clustering/assignment.cpp
  src/clustering/kmeans.cpp
  src/clustering/lloyd.cpp
  src/clustering/small_dots.cpp
  src/temporal/window.cpp
  src/temporal/segmenter.cpp
  src/temporal/presets.cpp
  src/temporal/online_bank.cpp
  src/temporal/run.cpp
  src/temporal/comm.cpp
  src/temporal/global_kmeans.cpp
  src/temporal/shard.cpp
  src/temporal/steal.cpp
  src/metrics/metrics.cpp
  src/metrics/ground_truth.cpp
  src/metrics/eval_job.cpp
  src/io/run_json.cpp
  src/viz/palette.cpp
  src/viz/report.cpp
  src/viz/viz_api.cpp
  src/demo/synthetic.cpp
)
target_include_directories(frontier_seg
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_options(frontier_seg PRIVATE ${FS_WARNINGS})
# No FP traps are enabled anywhere; without this GCC will not if-convert the clamps in the
# vectorised exp/erf loops (control flow in loop) and they stay scalar.
set_source_files_properties(src/backbones/vec_math.cpp PROPERTIES COMPILE_OPTIONS -fno-trapping-math)
if(FRONTIER_SEG_NATIVE)
  target_compile_options(frontier_seg PRIVATE -march=native)
endif()
# The public headers (include/frontier_seg) use no third-party types, so every dependency is
# private; targets inside this tree that use the private src/ headers link OpenCV themselves.
# OpenCV's core and imgproc only: imgcodecs, videoio and ximgproc are the module's (below).
target_link_libraries(frontier_seg PRIVATE opencv_core opencv_imgproc PNG::PNG JPEG::JPEG ${CMAKE_DL_LIBS} PkgConfig::FS_BAGLIBS PkgConfig::FS_DEFLATE BZip2::BZip2 DNNL::dnnl OpenMP::OpenMP_CXX $<BUILD_INTERFACE:fs_blas> nlohmann_json::nlohmann_json)
target_include_directories(frontier_seg SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
if(MPI_C_FOUND)
  target_link_libraries(frontier_seg PRIVATE MPI::MPI_C)
  target_compile_definitions(frontier_seg PRIVATE FS_HAVE_MPI=1)
endif()
set_target_properties(frontier_seg PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION 0)
target_compile_definitions(frontier_seg PRIVATE FS_VERSION="${PROJECT_VERSION}")
add_library(frontier_seg::frontier_seg ALIAS frontier_seg)

# OpenCV's imgcodecs, videoio and ximgproc, loaded by libfrontier_seg only when a run needs them
# (src/io/opencv_module.hpp: why); built and installed next to it.
add_library(frontier_seg_opencv MODULE src/io/opencv_module_impl.cpp)
target_compile_options(frontier_seg_opencv PRIVATE ${FS_WARNINGS})
target_include_directories(frontier_seg_opencv PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_include_directories(frontier_seg_opencv SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(frontier_seg_opencv PRIVATE opencv_core opencv_imgcodecs opencv_videoio opencv_ximgproc)
set_target_properties(frontier_seg_opencv PROPERTIES PREFIX "lib" LIBRARY_OUTPUT_DIRECTORY $<TARGET_FILE_DIR:frontier_seg>)
add_dependencies(frontier_seg frontier_seg_opencv)

# Video files through FFmpeg: a shared library of its own next to libfrontier_seg, which loads it
# for the first video input (modules.hpp); tests and bench link it directly. A static build has
# no module to load: the decoder goes into libfrontier_seg.
if(BUILD_SHARED_LIBS)
  add_library(frontier_seg_video SHARED src/io/video_source.cpp)
  target_compile_options(frontier_seg_video PRIVATE ${FS_WARNINGS})
  target_include_directories(frontier_seg_video PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_include_directories(frontier_seg_video SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(frontier_seg_video PRIVATE frontier_seg opencv_core opencv_imgproc PkgConfig::FS_AVLIBS)
  set_target_properties(frontier_seg_video PROPERTIES LIBRARY_OUTPUT_DIRECTORY $<TARGET_FILE_DIR:frontier_seg>)
  install(TARGETS frontier_seg_video LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
else()
  target_sources(frontier_seg PRIVATE src/io/video_source.cpp)
  target_link_libraries(frontier_seg PRIVATE PkgConfig::FS_AVLIBS)
  target_compile_definitions(frontier_seg PRIVATE FS_VIDEO_BUILTIN=1)
  add_library(frontier_seg_video INTERFACE)
endif()

# The CLI's executable lives in libexec/; `frontier-seg` (bin/, and build/ in the tree) is a libc-only
# launcher that starts it with glibc's malloc on transparent huge pages (tools/launcher.c: why).
# The launcher is compiled twice, for the build tree's layout and for the installed one.
add_executable(frontier-seg-cli tools/frontier_seg.cpp tools/progress.cpp)
set_target_properties(frontier-seg-cli PROPERTIES OUTPUT_NAME frontier-seg RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/libexec)
target_compile_options(frontier-seg-cli PRIVATE ${FS_WARNINGS})
target_include_directories(frontier-seg-cli PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(frontier-seg-cli PRIVATE frontier_seg opencv_core opencv_imgproc CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_definitions(frontier-seg-cli PRIVATE FS_VERSION="${PROJECT_VERSION}")
target_include_directories(frontier-seg-cli SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
add_executable(frontier-seg tools/launcher.c)
target_compile_definitions(frontier-seg PRIVATE FS_CLI_RELPATH="libexec/frontier-seg")
add_dependencies(frontier-seg frontier-seg-cli)
add_dependencies(frontier-seg-cli frontier_seg_video)
add_executable(frontier-seg-installed-launcher tools/launcher.c)
target_compile_definitions(frontier-seg-installed-launcher PRIVATE FS_CLI_RELPATH="../${CMAKE_INSTALL_LIBEXECDIR}/frontier-seg")
set_target_properties(frontier-seg-installed-launcher PROPERTIES OUTPUT_NAME frontier-seg RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/install-launcher)

if(FRONTIER_SEG_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FRONTIER_SEG_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(FRONTIER_SEG_FUZZ)
  add_subdirectory(fuzz)
endif()

include(CMakePackageConfigHelpers)
install(TARGETS frontier_seg EXPORT frontier_segTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS frontier_seg_opencv LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS frontier-seg-installed-launcher RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS frontier-seg-cli RUNTIME DESTINATION ${CMAKE_INSTALL_LIBEXECDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT frontier_segTargets NAMESPACE frontier_seg:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/frontier_seg)
configure_package_config_file(cmake/frontier_segConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/frontier_segConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/frontier_seg)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/frontier_segConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/frontier_segConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/frontier_segConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/frontier_seg)
configure_file(cmake/frontier_seg.pc.in ${CMAKE_CURRENT_BINARY_DIR}/frontier_seg.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/frontier_seg.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
