// Segment a video offline and write one 16-bit label PNG per frame.
//   segment_video VIDEO OUTDIR
#include <frontier_seg/backbone.hpp>
#include <frontier_seg/error.hpp>
#include <frontier_seg/opencv.hpp>
#include <frontier_seg/segmenter.hpp>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <string>

int main(int argc, char** argv) {
  if (argc != 3) return std::fprintf(stderr, "usage: segment_video VIDEO OUTDIR\n"), 2;
  const std::string out = argv[2];
  try {
    frontier_seg::PipelineParams params;  // the paper's defaults; run.json of the CLI lists them all
    params.window = 20;
    auto backbone = frontier_seg::make_backbone({"color", "", -1});
    frontier_seg::Segmenter seg(params, *backbone, out + "/cache");
    cv::VideoCapture cap(argv[1]);
    if (!cap.isOpened()) return std::fprintf(stderr, "cannot open %s\n", argv[1]), 1;
    for (cv::Mat frame; cap.read(frame);) seg.add_frame(frontier_seg::view_bgr(frame));
    seg.finish();
    for (std::size_t i = 0; i < seg.frames(); ++i) {
      frontier_seg::LabelMap labels = seg.labels(i);
      cv::imwrite(out + "/labels_" + std::to_string(i) + ".png", frontier_seg::as_mat(labels));
    }
    std::printf("%zu frames, %d terrain clusters -> %s\n", seg.frames(), seg.clusters(), out.c_str());
  } catch (const frontier_seg::Error& e) {
    return std::fprintf(stderr, "error: %s\n", e.what()), 1;
  }
  return 0;
}
