// Frames from a live callback, shaped like a ROS 2 sensor_msgs/Image subscription, segmented
// online; each finished frame is "published" as a mono16 label image with the list of cluster ids
// and an rgb8 overlay. Only the fake camera in main() uses OpenCV.
//   live_callback FRAMES_DIR_OR_VIDEO [N]
#include <frontier_seg/backbone.hpp>
#include <frontier_seg/error.hpp>
#include <frontier_seg/online.hpp>
#include <frontier_seg/viz.hpp>

#include <cstdio>
#include <cstring>
#include <deque>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

// The fields of sensor_msgs/msg/Image that matter here.
struct ImageMsg {
  std::int32_t sec = 0;
  std::uint32_t nanosec = 0;
  std::uint32_t height = 0, width = 0;
  std::string encoding;  // "rgb8", "bgr8" or "mono8" in; "mono16" / "rgb8" out
  std::uint32_t step = 0;
  std::vector<std::uint8_t> data;
};

class TerrainNode {
 public:
  TerrainNode() : backbone_(frontier_seg::make_backbone({"color", "", -1})), seg_(params(), *backbone_) {}

  // The subscription callback.
  void on_image(const ImageMsg& msg) {
    frontier_seg::ImageView view;
    view.width = static_cast<int>(msg.width);
    view.height = static_cast<int>(msg.height);
    view.stride = msg.step;
    view.data = msg.data.data();
    view.format = msg.encoding == "bgr8" ? frontier_seg::PixelFormat::BGR8
                : msg.encoding == "mono8" ? frontier_seg::PixelFormat::GRAY8 : frontier_seg::PixelFormat::RGB8;
    recent_.push_back(msg);  // kept until its labels are out (at most one window)
    for (auto& done : seg_.push(view)) publish(done);
  }
  void shutdown() {
    for (auto& done : seg_.flush()) publish(done);
  }
  std::size_t published = 0;
  ImageMsg last_labels, last_overlay;

 private:
  static frontier_seg::PipelineParams params() {
    frontier_seg::PipelineParams p;
    p.window = 5;  // labels are final 5 frames after arrival
    p.superpixels.size = 256;
    p.superpixels.region_size = 16;
    p.k_local = 40;
    p.k_global = 16;
    return p;
  }
  void publish(frontier_seg::EmittedFrame& f) {
    const ImageMsg& src = recent_.front();
    ImageMsg labels;
    labels.sec = src.sec;
    labels.nanosec = src.nanosec;
    labels.width = static_cast<std::uint32_t>(f.labels.width);
    labels.height = static_cast<std::uint32_t>(f.labels.height);
    labels.encoding = "mono16";
    labels.step = labels.width * 2;
    labels.data.resize(f.labels.labels.size() * 2);
    std::memcpy(labels.data.data(), f.labels.labels.data(), labels.data.size());  // little-endian host
    const std::vector<std::uint16_t> ids = frontier_seg::cluster_ids(f.labels);
    frontier_seg::ImageView view{static_cast<int>(src.width), static_cast<int>(src.height), src.step,
                                 src.encoding == "bgr8" ? frontier_seg::PixelFormat::BGR8 : frontier_seg::PixelFormat::RGB8,
                                 src.data.data()};
    ImageMsg overlay = labels;
    overlay.encoding = "rgb8";
    overlay.step = labels.width * 3;
    overlay.data = frontier_seg::overlay_rgb(view, f.labels);
    std::printf("stamp %d.%09u: frame %zu, %zu clusters in view, %zu in the model\n", labels.sec, labels.nanosec, f.index,
                ids.size(), static_cast<std::size_t>(seg_.clusters()));
    last_labels = std::move(labels);
    last_overlay = std::move(overlay);
    recent_.pop_front();
    ++published;
  }
  std::unique_ptr<frontier_seg::Backbone> backbone_;
  frontier_seg::OnlineSegmenter seg_;
  std::deque<ImageMsg> recent_;
};

int main(int argc, char** argv) {
  if (argc < 2) return std::fprintf(stderr, "usage: live_callback FRAMES_DIR_OR_VIDEO [N]\n"), 2;
  const int n = argc > 2 ? std::atoi(argv[2]) : 20;
  try {
    TerrainNode node;
    std::vector<cv::String> files;
    cv::VideoCapture cap;
    if (std::filesystem::is_directory(argv[1])) cv::glob(std::string(argv[1]) + "/*.png", files);
    else cap.open(argv[1]);
    for (int i = 0; i < n; ++i) {
      cv::Mat bgr;
      if (!files.empty()) {
        if (i >= static_cast<int>(files.size())) break;
        bgr = cv::imread(files[static_cast<std::size_t>(i)]);
      } else if (!cap.read(bgr)) {
        break;
      }
      ImageMsg msg;  // what a camera driver would publish
      msg.sec = i / 10;
      msg.nanosec = static_cast<std::uint32_t>(i % 10) * 100000000u;
      msg.width = static_cast<std::uint32_t>(bgr.cols);
      msg.height = static_cast<std::uint32_t>(bgr.rows);
      msg.encoding = "bgr8";
      msg.step = msg.width * 3;
      msg.data.assign(bgr.data, bgr.data + bgr.total() * 3);
      node.on_image(msg);
    }
    node.shutdown();
    if (node.published == 0) return std::fprintf(stderr, "no frames\n"), 1;
    cv::Mat ov(static_cast<int>(node.last_overlay.height), static_cast<int>(node.last_overlay.width), CV_8UC3,
               node.last_overlay.data.data());
    cv::Mat bgr;
    cv::cvtColor(ov, bgr, cv::COLOR_RGB2BGR);
    cv::imwrite("live_overlay.png", bgr);
    std::printf("published %zu frames; last overlay in live_overlay.png\n", node.published);
  } catch (const frontier_seg::Error& e) {
    return std::fprintf(stderr, "error: %s\n", e.what()), 1;
  }
  return 0;
}
