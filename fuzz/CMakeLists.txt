# libFuzzer targets for every parser of outside data. Configure with clang and
# -DFRONTIER_SEG_FUZZ=ON (scripts/fuzz.sh does it); each target runs with its seed corpus in corpus/.
set(FUZZ_TARGETS safetensors colormap list_file run_json npy window indexed_png png_frame mcap ros1 cdr db3_message)
foreach(t ${FUZZ_TARGETS})
  add_executable(fuzz_${t} fuzz_${t}.cpp)
  target_include_directories(fuzz_${t} PRIVATE ${PROJECT_SOURCE_DIR}/src)
  target_compile_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(fuzz_${t} PRIVATE frontier_seg ${OpenCV_LIBS} nlohmann_json::nlohmann_json)
  target_include_directories(fuzz_${t} SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
endforeach()
