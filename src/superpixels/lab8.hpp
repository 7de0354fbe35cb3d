// 8-bit BGR -> 8-bit CIELAB, byte for byte what OpenCV 4.6's cvtColor(COLOR_BGR2Lab) gives.
#pragma once

#include <cstddef>
#include <cstdint>

namespace frontier_seg {

/// Converts n interleaved BGR pixels to interleaved Lab (L*255/100, a+128, b+128), the fixed-point
/// sRGB / D65 conversion of OpenCV's 8-bit path. OpenCV fills every colour table it has (the float
/// and Luv ones, a 3-D LUT) on its first Lab conversion: ~0.13 s of one core before the first
/// frame's superpixels, on the critical path of every command. This fills only the two small
/// tables the 8-bit path reads (~1 ms). tests/test_superpixels.cpp compares all 2^24 colours.
/// vector false: the scalar loop only (what a CPU without AVX2 runs; for the tests).
void bgr8_to_lab8(std::size_t n, const std::uint8_t* bgr, std::uint8_t* lab, bool vector = true);
bool bgr8_to_lab8_has_vector_path();

}  // namespace frontier_seg
