# Examples built against an installed Frontier-Seg only:
#   cmake -S examples -B build-examples -DCMAKE_PREFIX_PATH=/your/prefix && cmake --build build-examples
cmake_minimum_required(VERSION 3.18)
project(frontier_seg_examples LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(frontier_seg CONFIG REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)

add_executable(segment_video segment_video.cpp)
target_link_libraries(segment_video PRIVATE frontier_seg::frontier_seg ${OpenCV_LIBS})

# The callback itself uses no OpenCV; OpenCV only plays the camera driver in main().
add_executable(live_callback live_callback.cpp)
target_link_libraries(live_callback PRIVATE frontier_seg::frontier_seg ${OpenCV_LIBS})
