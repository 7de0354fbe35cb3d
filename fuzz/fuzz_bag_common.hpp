#pragma once
// Shared by the bag fuzzers: read every topic of a bag to its end, decoding image messages.
#include <cstdint>

#include "frontier_seg/error.hpp"
#include "io/bag/bag_reader.hpp"
#include "io/bag/ros_image.hpp"

inline void drain_bag(frontier_seg::bag::BagReader& r) {
  using namespace frontier_seg::bag;
  for (const TopicInfo& t : r.topics()) {
    r.select(t.name);
    BagMessage m;
    for (int n = 0; n < 10000; ++n) {
      try {
        if (!r.next(m)) break;
        const ImageKind k = image_kind(t.type);
        if (k == ImageKind::None) continue;
        const ImageMsg im = t.encoding == "ros1" ? decode_ros1(k, m.data, m.size, "msg") : decode_cdr(k, m.data, m.size, "msg");
        (void)to_bgr(im, "msg");
      } catch (const frontier_seg::Error&) {
        // a bad message: the next one is read (as --skip-bad does)
      }
    }
    // Seeking through the index (a rank moving to its block): counts and offsets come from the file.
    try {
      r.select(t.name);
      for (std::uint64_t k : {1, 3, 2}) {
        (void)r.skip(k);
        BagMessage m;
        if (!r.next(m)) break;
      }
    } catch (const frontier_seg::Error&) {
    }
  }
}
