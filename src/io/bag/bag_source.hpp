#pragma once
// Bags as frame sources: one image topic's messages, decoded to BGR8, with their stamps.
#include <memory>
#include <string>
#include <vector>

#include "io/frame_source.hpp"

namespace frontier_seg {

/// A bag's image topic as frames. `topic` empty: the bag's only image topic (else Error(Input)
/// listing them). Frames are named <topic>_<message index>, e.g. camera_image_raw_000017.
std::unique_ptr<FrameSource> open_bag_source(const std::string& path, const std::string& topic, int stride);

struct BagTopicRow {
  std::string name, type;
  std::uint64_t count = 0;
  bool image = false;
  int width = 0, height = 0;  ///< of the first message (images only; 0 when it does not decode)
  std::string encoding;       ///< of the first message (Image: encoding; CompressedImage: format)
};
/// Every topic of the bag, with the first image's size and encoding on image topics.
std::vector<BagTopicRow> bag_topics(const std::string& path, std::string* format = nullptr);

}  // namespace frontier_seg
