#include "io/video_source.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <vector>

#include <opencv2/core.hpp>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/display.h>
#include <libswscale/swscale.h>
}

#include "frontier_seg/error.hpp"

namespace frontier_seg {

namespace {

std::string av_error(int e) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(e, buf, sizeof buf);
  return buf;
}

struct FormatClose {
  void operator()(AVFormatContext* f) const { avformat_close_input(&f); }
};
using FormatPtr = std::unique_ptr<AVFormatContext, FormatClose>;
struct CodecFree {
  void operator()(AVCodecContext* c) const { avcodec_free_context(&c); }
};
struct PacketFree {
  void operator()(AVPacket* p) const { av_packet_free(&p); }
};
struct FrameFree {
  void operator()(AVFrame* f) const { av_frame_free(&f); }
};

// The library never prints; FFmpeg would, to stderr, for every damaged packet. Set at every open:
// OpenCV's video writer raises the level again when it first starts (--video).
void quiet_ffmpeg() { av_log_set_level(AV_LOG_QUIET); }

// The container opened, its best video stream picked and every other stream left unread.
FormatPtr open_format(const std::string& path, int& stream, const AVCodec** codec) {
  quiet_ffmpeg();
  AVFormatContext* raw = nullptr;
  int e = avformat_open_input(&raw, path.c_str(), nullptr, nullptr);
  if (e < 0)
    throw Error(ErrorKind::Input, path,
                "cannot open as a video (not a folder, list file, image or video FFmpeg can decode): " + av_error(e));
  FormatPtr fmt(raw);
  if ((e = avformat_find_stream_info(raw, nullptr)) < 0)
    throw Error(ErrorKind::Input, path, "cannot read the video's stream information: " + av_error(e));
  stream = av_find_best_stream(raw, AVMEDIA_TYPE_VIDEO, -1, -1, codec, 0);
  if (stream == AVERROR_DECODER_NOT_FOUND) throw Error(ErrorKind::Input, path, "no decoder for the video stream's codec");
  if (stream < 0) throw Error(ErrorKind::Input, path, "cannot open as a video: the file holds no video stream");
  for (unsigned s = 0; s < raw->nb_streams; ++s)
    if (static_cast<int>(s) != stream) raw->streams[s]->discard = AVDISCARD_ALL;
  return fmt;
}

}  // namespace

struct VideoFileSource::Decoder {
  FormatPtr fmt;
  int stream = -1;
  std::unique_ptr<AVCodecContext, CodecFree> ctx;
  std::unique_ptr<AVPacket, PacketFree> pkt;
  std::unique_ptr<AVFrame, FrameFree> frame;
  SwsContext* sws = nullptr;
  bool flushed = false;  // the end-of-stream packet was sent: only buffered frames remain
  int rotation = 0;      // clockwise degrees the display matrix asks for (0, 90, 180, 270)

  explicit Decoder(const std::string& path) {
    const AVCodec* codec = nullptr;
    fmt = open_format(path, stream, &codec);
    ctx.reset(avcodec_alloc_context3(codec));
    pkt.reset(av_packet_alloc());
    frame.reset(av_frame_alloc());
    if (!ctx || !pkt || !frame) throw Error(ErrorKind::Input, path, "out of memory opening the video decoder");
    const AVStream* st = fmt->streams[stream];
    int e = avcodec_parameters_to_context(ctx.get(), st->codecpar);
    ctx->thread_count = 0;  // as many as FFmpeg finds useful; the output does not depend on it
    ctx->thread_type = FF_THREAD_FRAME | FF_THREAD_SLICE;
    if (e < 0 || (e = avcodec_open2(ctx.get(), codec, nullptr)) < 0)
      throw Error(ErrorKind::Input, path, "cannot open the video decoder: " + av_error(e));
    // Phone and action cameras store portrait video as landscape plus a rotation; show it upright,
    // as cv::VideoCapture does.
    if (const std::uint8_t* m = av_stream_get_side_data(st, AV_PKT_DATA_DISPLAYMATRIX, nullptr)) {
      const double a = -av_display_rotation_get(reinterpret_cast<const std::int32_t*>(m));
      if (std::isfinite(a)) rotation = ((static_cast<int>(std::lround(a / 90.0)) % 4 + 4) % 4) * 90;
    }
  }
  ~Decoder() { sws_freeContext(sws); }
  Decoder(const Decoder&) = delete;
  Decoder& operator=(const Decoder&) = delete;

  // Damaged packets are passed over, as cv::VideoCapture does: their frame is missing, the
  // stream goes on.
  bool receive() {
    for (;;) {
      const int e = avcodec_receive_frame(ctx.get(), frame.get());
      if (e == 0) return true;
      if (e == AVERROR_EOF || (flushed && e == AVERROR(EAGAIN))) return false;
      if (flushed) continue;  // a decode error while draining: the next buffered frame
      for (;;) {
        if (av_read_frame(fmt.get(), pkt.get()) < 0) {
          avcodec_send_packet(ctx.get(), nullptr);
          flushed = true;
          break;
        }
        const bool ours = pkt->stream_index == stream;
        if (ours) avcodec_send_packet(ctx.get(), pkt.get());
        av_packet_unref(pkt.get());
        if (ours) break;
      }
    }
  }

  // The decoded frame's timestamp: its packet's, else FFmpeg's guess.
  std::int64_t pts() const { return frame->pts != AV_NOPTS_VALUE ? frame->pts : frame->best_effort_timestamp; }

  void to_bgr(cv::Mat& bgr) {
    const int w = frame->width, h = frame->height;
    sws = sws_getCachedContext(sws, w, h, static_cast<AVPixelFormat>(frame->format), w, h, AV_PIX_FMT_BGR24, SWS_BICUBIC,
                               nullptr, nullptr, nullptr);
    cv::Mat out(h, w, CV_8UC3);
    std::uint8_t* dst[4] = {out.data, nullptr, nullptr, nullptr};
    int dst_stride[4] = {static_cast<int>(out.step[0]), 0, 0, 0};
    if (!sws || sws_scale(sws, frame->data, frame->linesize, 0, h, dst, dst_stride) != h) {
      bgr.release();
      return;
    }
    if (rotation == 90) cv::rotate(out, bgr, cv::ROTATE_90_CLOCKWISE);
    else if (rotation == 180) cv::rotate(out, bgr, cv::ROTATE_180);
    else if (rotation == 270) cv::rotate(out, bgr, cv::ROTATE_90_COUNTERCLOCKWISE);
    else bgr = out;
  }
};

// Every frame's timestamp and the keyframes, from one pass over the packets (no decoding).
struct VideoFileSource::Index {
  std::vector<std::int64_t> pts;  // frame n's presentation timestamp, display order
  struct Key {
    std::int64_t pts;
  };
  std::vector<Key> keys;  // decode order
  bool usable = false;
  bool complete = false;  // every packet was read (pts.size() counts them, usable or not)

  explicit Index(const std::string& path) {
    int stream = -1;
    FormatPtr fmt = open_format(path, stream, nullptr);
    std::unique_ptr<AVPacket, PacketFree> owner(av_packet_alloc());
    AVPacket* pkt = owner.get();
    if (!pkt) return;
    bool ok = true, first = true;
    int e = 0;
    while ((e = av_read_frame(fmt.get(), pkt)) >= 0) {
      // Packets a container's edit list cuts are decoded but never shown: not frames.
      if (pkt->stream_index == stream && !(pkt->flags & AV_PKT_FLAG_DISCARD)) {
        const bool key = (pkt->flags & AV_PKT_FLAG_KEY) != 0;
        // A stream must open on a keyframe that is shown first, or the decoder drops what it
        // cannot decode at the start and the numbering by timestamp would not be the decoder's.
        if (pkt->pts == AV_NOPTS_VALUE || pkt->size <= 0 || (first && !key)) ok = false;
        pts.push_back(pkt->pts);
        if (key) keys.push_back({pkt->pts});
        first = false;
      }
      av_packet_unref(pkt);
    }
    complete = e == AVERROR_EOF;
    if (!complete || pts.empty() || keys.empty()) ok = false;
    if (ok && keys.front().pts != *std::min_element(pts.begin(), pts.end())) ok = false;
    std::sort(pts.begin(), pts.end());
    if (std::adjacent_find(pts.begin(), pts.end()) != pts.end()) ok = false;
    usable = ok;
  }
};

VideoFileSource::VideoFileSource(const std::string& path, int stride)
    : path_(path),
      stem_(std::filesystem::path(path).stem().string()),
      stride_(stride),
      dec_(std::make_unique<Decoder>(path)),
      index_(std::make_unique<Index>(path)) {
  const AVStream* st = dec_->fmt->streams[dec_->stream];
  AVRational r = st->avg_frame_rate.num > 0 && st->avg_frame_rate.den > 0 ? st->avg_frame_rate : st->r_frame_rate;
  if (r.num > 0 && r.den > 0) fps_ = av_q2d(r);
  // The packets' count; without a usable index as cv::VideoCapture's (the container's, else
  // duration x rate), else the packets' count all the same (a raw H.264 stream has no timestamps,
  // no count and no duration, but one frame per packet).
  double n = index_->usable ? static_cast<double>(index_->pts.size()) : static_cast<double>(st->nb_frames);
  if (n <= 0 && dec_->fmt->duration > 0 && fps_ > 0)
    n = std::floor(static_cast<double>(dec_->fmt->duration) / AV_TIME_BASE * fps_ + 0.5);
  if (n <= 0 && index_->complete) n = static_cast<double>(index_->pts.size());
  if (n > 0) hint_ = static_cast<std::size_t>((n + stride - 1) / stride);
}

VideoFileSource::~VideoFileSource() = default;

double VideoFileSource::fps() const {
  const double f = fps_ / stride_;
  return f > 0 && f < 1000 ? f : 0;
}

std::size_t VideoFileSource::exact_size() {
  const Index& ix = *index_;
  if (!ix.usable) return 0;
  const std::size_t stride = static_cast<std::size_t>(stride_);
  return (ix.pts.size() + stride - 1) / stride;
}

bool VideoFileSource::indexed() const { return index_->usable; }

bool VideoFileSource::receive() {
  if (!dec_->receive()) return false;
  ++frames_decoded_;
  return true;
}

bool VideoFileSource::take(std::size_t& raw) {
  if (held_) {
    held_ = false;
    raw = held_raw_;
    return true;
  }
  if (!receive()) return false;
  raw = raw_;
  if (index_->usable) {
    const std::vector<std::int64_t>& pts = index_->pts;
    const std::int64_t p = dec_->pts();
    if (raw >= pts.size() || pts[raw] != p) {
      const auto it = std::lower_bound(pts.begin(), pts.end(), p);
      if (p != AV_NOPTS_VALUE && it != pts.end() && *it == p && static_cast<std::size_t>(it - pts.begin()) >= raw)
        raw = static_cast<std::size_t>(it - pts.begin());
      else  // a decoder that makes up its own timestamps (packed B-frames): count frames from here
        index_->usable = false;
    }
  }
  return true;
}

void VideoFileSource::hold(std::size_t raw) {
  held_ = true;
  held_raw_ = raw;
}

void VideoFileSource::fill(FrameRef& ref, std::size_t raw) {
  ref.index = raw / static_cast<std::size_t>(stride_);
  ref.input = path_ + "#" + std::to_string(raw);
  char buf[32];
  std::snprintf(buf, sizeof buf, "_%06zu", raw);
  ref.name = stem_ + buf;
}

bool VideoFileSource::skip(FrameRef& ref) {
  const std::size_t stride = static_cast<std::size_t>(stride_);
  for (;;) {
    std::size_t raw = 0;
    if (!take(raw)) return false;
    if (raw > raw_) {  // frames raw_ .. raw - 1 did not decode: report the first one the stride keeps
      const std::size_t bad = (raw_ + stride - 1) / stride * stride;
      if (bad < raw) {
        hold(raw);
        raw_ = bad + 1;
        throw Error(ErrorKind::Input, path_ + "#" + std::to_string(bad), "video frame does not decode (a damaged packet)");
      }
    }
    raw_ = raw + 1;
    if (raw % stride != 0) continue;
    fill(ref, raw);
    return true;
  }
}

bool VideoFileSource::next(cv::Mat& bgr, FrameRef& ref) {
  if (!skip(ref)) return false;
  dec_->to_bgr(bgr);
  if (bgr.empty()) throw Error(ErrorKind::Input, ref.input, "cannot convert the decoded video frame to BGR");
  return true;
}

void VideoFileSource::reopen() {
  dec_ = std::make_unique<Decoder>(path_);
  raw_ = 0;
  held_ = false;
}

bool VideoFileSource::advance(std::size_t raw) {
  if (raw < raw_) reopen();
  while (raw_ < raw) {
    std::size_t got = 0;
    if (!take(got)) return false;
    if (got >= raw) {  // the target, or the frame after it where it did not decode (skip() says so)
      hold(got);
      raw_ = raw;
      return true;
    }
    raw_ = got + 1;
  }
  return true;
}

bool VideoFileSource::seek(std::size_t i) {
  const std::size_t stride = static_cast<std::size_t>(stride_);
  const std::size_t raw = i * stride;
  if (jump(raw)) return true;
  // Past the last frame: true only at the end itself (frame count = i after the stride).
  return raw_ < raw && (raw_ + stride - 1) / stride == i;
}

bool VideoFileSource::jump(std::size_t raw) {
  if (raw == raw_) return true;
  const Index& ix = *index_;
  if (!ix.usable) return advance(raw);
  const std::size_t n = ix.pts.size();
  if (raw > n) {
    jump(n);
    return false;
  }
  if (raw == n) {  // the end: land on the last frame and pass it
    std::size_t got = 0;
    if (!jump(n - 1) || !take(got)) return false;
    raw_ = n;
    return true;
  }
  const std::int64_t target = ix.pts[raw];
  std::size_t key = ix.keys.size();
  for (std::size_t k = 0; k < ix.keys.size(); ++k)
    if (ix.keys[k].pts <= target) key = k;
  // No keyframe between here and the target: decoding on is what a jump would do, minus the jump.
  if (raw > raw_ && (key == ix.keys.size() || ix.keys[key].pts <= ix.pts[raw_])) return advance(raw);
  Decoder& d = *dec_;
  // Demuxers index keyframes by presentation time (Matroska) or by decode time plus a shift (MP4),
  // so a seek to the keyframe's timestamp may land one keyframe late: then the one before it.
  for (int tries = 0; key < ix.keys.size() && tries < 3; ++tries, key = key > 0 ? key - 1 : ix.keys.size()) {
    if (av_seek_frame(d.fmt.get(), d.stream, ix.keys[key].pts, AVSEEK_FLAG_BACKWARD) < 0) break;
    avcodec_flush_buffers(d.ctx.get());
    d.flushed = held_ = false;
    // Landed on that keyframe or one before it: from there every frame shown at or after it
    // decodes as it does when read from the start (the frames before it are dropped, also an open
    // GOP's leading frames, whose references lie before the keyframe).
    bool first = true, late = false;
    while (receive()) {
      const std::int64_t p = d.pts();
      if (p == AV_NOPTS_VALUE) break;
      if (p == target) {
        hold(raw);
        raw_ = raw;
        return true;
      }
      if (p > target) {
        late = first;
        break;
      }
      first = false;
    }
    if (!late) break;
  }
  // The jump did not land on the frame (a demuxer that seeks inexactly, a damaged file): decode
  // from the start.
  reopen();
  return advance(raw);
}

}  // namespace frontier_seg

// The entry frame_source.cpp looks up when libfrontier_seg_video is a module of its own (modules.hpp).
extern "C" __attribute__((visibility("default"))) frontier_seg::FrameSource* frontier_seg_open_video(const std::string& path, int stride) {
  return new frontier_seg::VideoFileSource(path, stride);
}
