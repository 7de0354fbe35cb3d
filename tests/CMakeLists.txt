find_package(GTest REQUIRED)
include(GoogleTest)

add_executable(frontier_seg_tests
  test_main.cpp
  test_pooling.cpp
  test_kmeans.cpp
  test_frame_source.cpp
  test_video_source.cpp
  test_metrics.cpp
  test_ground_truth.cpp
  test_window.cpp
  test_shard.cpp
  test_pipeline.cpp
  test_camvid.cpp
  test_backbones.cpp
  test_resume.cpp
  test_online.cpp
  test_superpixels.cpp
  test_bags.cpp
  test_image_codec.cpp
  test_run_json.cpp
)
target_include_directories(frontier_seg_tests PRIVATE ${PROJECT_SOURCE_DIR}/src ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(frontier_seg_tests SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_compile_options(frontier_seg_tests PRIVATE ${FS_WARNINGS})
target_compile_definitions(frontier_seg_tests PRIVATE
  FS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  FS_CLI="$<TARGET_FILE:frontier-seg>")
target_link_libraries(frontier_seg_tests PRIVATE frontier_seg frontier_seg_video ${OpenCV_LIBS} PNG::PNG GTest::gtest nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX)
gtest_discover_tests(frontier_seg_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
# OMP_DYNAMIC=true lets OpenMP hand out smaller teams than oneDNN planned its products for (on a
# loaded machine it does: the k-means distances came out wrong); the library turns it off.
add_test(NAME unit.dynamic_teams COMMAND frontier_seg_tests --gtest_filter=KMeans.*:GlobalKMeans.*:Segmenter.ThreadCountDoesNotChangeTheLabels)
set_tests_properties(unit.dynamic_teams PROPERTIES ENVIRONMENT "OMP_DYNAMIC=true" TIMEOUT 600)

# End-to-end tests of the command-line tool.
file(GLOB CLI_TESTS ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_*.sh)
foreach(t ${CLI_TESTS})
  get_filename_component(name ${t} NAME_WE)
  string(REGEX REPLACE "^test_" "" name ${name})
  add_test(NAME cli.${name} COMMAND bash ${t} $<TARGET_FILE:frontier-seg> ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli.${name} PROPERTIES TIMEOUT 600)
endforeach()
