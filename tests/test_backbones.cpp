// Parity of the C++ backbones with the PyTorch references in scripts/make_fixtures.py, and strict
// weight loading.
#include <gtest/gtest.h>

#include <omp.h>

#include <cmath>
#include <functional>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "backbones/attention.hpp"
#include "backbones/dinov2.hpp"
#include "backbones/image_tensor.hpp"
#include "backbones/mobilenetv2.hpp"
#include "backbones/onednn.hpp"
#include "backbones/safetensors.hpp"
#include "backbones/vec_math.hpp"
#include "frontier_seg/error.hpp"
#include "io/image_convert.hpp"
#include "io/npy.hpp"
#include "test_util.hpp"

using namespace frontier_seg;

namespace {

const std::string kFix = std::string(FS_SOURCE_DIR) + "/tests/fixtures/";

std::vector<float> npy(const std::string& name, std::vector<std::size_t>& shape) { return read_npy(kFix + name, shape); }

// RGB8 image stored as float32 [H, W, 3] by the fixture script.
cv::Mat fixture_image(const std::string& name) {
  std::vector<std::size_t> s;
  std::vector<float> v = npy(name, s);
  cv::Mat m(static_cast<int>(s[0]), static_cast<int>(s[1]), CV_8UC3);
  for (std::size_t i = 0; i < v.size(); ++i) m.data[i] = static_cast<std::uint8_t>(v[i]);
  return m;
}

std::vector<float> token_sequence(const FeatureMap& fm) {
  std::vector<float> seq(fm.cls);
  seq.insert(seq.end(), fm.registers.begin(), fm.registers.end());
  seq.insert(seq.end(), fm.data.begin(), fm.data.end());
  return seq;
}

void expect_close(const std::vector<float>& got, const std::string& expected_file, double bound) {
  std::vector<std::size_t> s;
  std::vector<float> want = npy(expected_file, s);
  ASSERT_EQ(got.size(), want.size()) << expected_file;
  const double e = fst::nmse(got.data(), want.data(), want.size());
  EXPECT_LE(e, bound) << expected_file;
  std::printf("[parity] %s: NMSE %.3g\n", expected_file.c_str(), e);
}

std::string bytes_of(const nlohmann::json& header, const std::string& data) {
  std::string h = header.dump();
  std::string out(8, '\0');
  const std::uint64_t n = h.size();
  std::memcpy(&out[0], &n, 8);
  return out + h + data;
}

void expect_bad(const std::string& bytes, const std::string& needle) {
  try {
    SafeTensors st(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size(), "x.safetensors");
    FAIL() << "accepted; expected an error mentioning '" << needle << "'";
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::Weights);
    EXPECT_EQ(e.file(), "x.safetensors");
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

}  // namespace

TEST(DinoV2, ParityWithRegistersNativeGrid) {
  DinoV2 m(kFix + "dinov2_reg4.safetensors", -1);
  EXPECT_EQ(m.dim(), 128);
  EXPECT_EQ(m.registers(), 4);
  EXPECT_EQ(m.depth(), 2);
  cv::Mat img = fixture_image("image_56x56.npy");
  FeatureMap fm = m.extract(view_of(img, PixelFormat::RGB8));
  EXPECT_EQ(fm.h, 4);
  EXPECT_EQ(fm.w, 4);
  EXPECT_EQ(fm.n_registers(), 4);
  expect_close(token_sequence(fm), "dinov2_reg4_56x56.npy", 1e-6);
}

TEST(DinoV2, ParityWithInterpolatedPositionsAndUncoveredBorder) {
  DinoV2 m(kFix + "dinov2_reg4.safetensors", -1);
  cv::Mat img = fixture_image("image_75x90.npy");
  FeatureMap fm = m.extract(view_of(img, PixelFormat::RGB8));
  EXPECT_EQ(fm.h, 5);
  EXPECT_EQ(fm.w, 6);
  EXPECT_EQ(fm.extent_h, 70);
  EXPECT_EQ(fm.extent_w, 84);
  expect_close(token_sequence(fm), "dinov2_reg4_75x90.npy", 1e-6);
  DinoV2 h1(kFix + "dinov2_reg4.safetensors", 1);
  expect_close(token_sequence(h1.extract(view_of(img, PixelFormat::RGB8))), "dinov2_reg4_75x90_hidden1.npy", 1e-6);
}

TEST(DinoV2, ParityF16WeightsWithoutRegistersAndPrefix) {
  DinoV2 m(kFix + "dinov2_noreg_f16.safetensors", -1);
  EXPECT_EQ(m.registers(), 0);
  for (const char* size : {"56x56", "75x90"}) {
    cv::Mat img = fixture_image(std::string("image_") + size + ".npy");
    FeatureMap fm = m.extract(view_of(img, PixelFormat::RGB8));
    EXPECT_TRUE(fm.registers.empty());
    expect_close(token_sequence(fm), std::string("dinov2_noreg_f16_") + size + ".npy", 1e-6);
  }
}

TEST(DinoV2, BgrAndRgbViewsAgree) {
  DinoV2 m(kFix + "dinov2_reg4.safetensors", -1);
  cv::Mat rgb = fixture_image("image_56x56.npy"), bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  EXPECT_EQ(m.extract(view_of(rgb, PixelFormat::RGB8)).data, m.extract(view_of(bgr, PixelFormat::BGR8)).data);
}

TEST(MobileNetV2, ParityHypercolumnAndLayers) {
  cv::Mat img = fixture_image("image_72x88.npy");
  MobileNetV2 hyper(kFix + "mnv2_w035.safetensors", -1);
  FeatureMap fm = hyper.extract(view_of(img, PixelFormat::RGB8));
  EXPECT_EQ(fm.h, 9);
  EXPECT_EQ(fm.w, 11);
  expect_close(fm.data, "mnv2_w035_hyper.npy", 1e-5);
  // The hypercolumn's parts, in order: features.6, .13, .17 (--layer-weights weighs them).
  const std::vector<int> parts = hyper.feature_blocks();
  ASSERT_EQ(parts.size(), 3u);
  EXPECT_EQ(parts[0] + parts[1] + parts[2], fm.dim);
  EXPECT_LT(parts[0], parts[1]);
  EXPECT_LT(parts[1], parts[2]);
  for (int l : {3, 18}) {
    MobileNetV2 m(kFix + "mnv2_w035.safetensors", l);
    EXPECT_EQ(m.feature_blocks(), std::vector<int>{m.dim()});
    expect_close(m.extract(view_of(img, PixelFormat::RGB8)).data, "mnv2_w035_layer" + std::to_string(l) + ".npy", 1e-5);
  }
}

TEST(MobileNetV2, RealImageNetWeightsOnRealFrame) {
  FS_REQUIRE_SHARED("weights/mobilenet_v2_imagenet.safetensors");
  const std::string frame = fst::shared_dir() + "/data/camvid/CamVid/val/0016E5_07959.png";
  if (!std::filesystem::exists(frame)) GTEST_SKIP() << "skipped: CamVid frame absent";
  cv::Mat bgr = cv::imread(frame)(cv::Rect(0, 0, 224, 224)).clone();
  MobileNetV2 m(shared_path, 18);  // normalisation (0.5/0.5) comes from the file's metadata
  FeatureMap fm = m.extract(view_of(bgr, PixelFormat::BGR8));
  EXPECT_EQ(fm.h, 7);
  EXPECT_EQ(fm.dim, 1280);
  expect_close(fm.data, "mnv2_imagenet_camvid_layer18.npy", 1e-5);
}

// bf16 against fp32 (NMSE <= 1e-3), on every path this CPU's oneDNN can run.
namespace {
bool bf16_runs_here() {
  // Without native bf16 oneDNN emulates it on AVX-512; below that it has no bf16 kernels.
  if (bf16_available() && !native_bf16()) std::cout << "(no native bf16 on this CPU (" << backbone_isa() << "): the bf16 path runs emulated)\n";
  return bf16_available();
}
}  // namespace

TEST(Precision, ParseAndResolve) {
  EXPECT_EQ(parse_precision("fp32"), Precision::F32);
  EXPECT_EQ(parse_precision("bf16"), Precision::BF16);
  EXPECT_EQ(parse_precision("auto"), Precision::Auto);
  EXPECT_THROW(parse_precision("fp16"), Error);
  EXPECT_EQ(resolve_precision(Precision::Auto), native_bf16() ? Precision::BF16 : Precision::F32);
  EXPECT_EQ(resolve_precision(Precision::F32), Precision::F32);
  EXPECT_EQ(resolve_precision(Precision::BF16), bf16_available() ? Precision::BF16 : Precision::F32);
  BackboneOptions bo;
  bo.precision = "half";
  EXPECT_THROW(make_backbone(bo), Error);
}

// On a CPU where oneDNN has no bf16 kernels (AVX2: scripts/check_isas.sh runs this on an emulated
// Haswell and Nehalem) --precision bf16 runs, as fp32, and says so; it used to fail at the first
// primitive ("could not create a primitive descriptor iterator"). Where bf16 runs, it is bf16.
TEST(Precision, Bf16WithoutKernelsRunsFp32AndSaysSo) {
  EXPECT_EQ(precision_warning("auto"), "");
  EXPECT_EQ(precision_warning("fp32"), "");
  const std::string w = precision_warning("bf16");
  EXPECT_EQ(w.empty(), native_bf16()) << w;
  EXPECT_EQ(w.find("no bf16 kernels") != std::string::npos, !bf16_available()) << w;
  const char* expect = bf16_available() ? "bf16" : "fp32";
  cv::Mat img = fixture_image("image_56x56.npy");
  DinoV2 d32(kFix + "dinov2_reg4.safetensors", -1, Precision::F32), d16(kFix + "dinov2_reg4.safetensors", -1, Precision::BF16);
  MobileNetV2 m32(kFix + "mnv2_w035.safetensors", -1, Precision::F32), m16(kFix + "mnv2_w035.safetensors", -1, Precision::BF16);
  EXPECT_EQ(d16.precision(), expect);
  EXPECT_EQ(m16.precision(), expect);
  const std::vector<float> da = token_sequence(d32.extract(view_of(img, PixelFormat::RGB8)));
  const std::vector<float> db = token_sequence(d16.extract(view_of(img, PixelFormat::RGB8)));
  const std::vector<float> ma = m32.extract(view_of(img, PixelFormat::RGB8)).data, mb = m16.extract(view_of(img, PixelFormat::RGB8)).data;
  if (bf16_available()) {
    EXPECT_NE(da, db);
    EXPECT_NE(ma, mb);
  } else {
    std::printf("[bf16] oneDNN ISA %s has no bf16 kernels: bf16 asked, fp32 run\n", backbone_isa().c_str());
    EXPECT_EQ(da, db);
    EXPECT_EQ(ma, mb);
  }
}

TEST(Precision, DinoV2Bf16MatchesFp32) {
  if (!bf16_runs_here()) GTEST_SKIP() << "skipped: oneDNN has no bf16 kernels on this CPU (" << backbone_isa() << ")";
  for (const char* weights : {"dinov2_reg4.safetensors", "dinov2_noreg_f16.safetensors"})
    for (const char* image : {"image_56x56.npy", "image_75x90.npy"}) {
      DinoV2 f32(kFix + weights, -1, Precision::F32), bf16(kFix + weights, -1, Precision::BF16);
      EXPECT_EQ(bf16.precision(), "bf16");
      cv::Mat img = fixture_image(image);
      const std::vector<float> a = token_sequence(f32.extract(view_of(img, PixelFormat::RGB8)));
      const std::vector<float> b = token_sequence(bf16.extract(view_of(img, PixelFormat::RGB8)));
      ASSERT_EQ(a.size(), b.size());
      const double e = fst::nmse(b.data(), a.data(), a.size());
      std::printf("[bf16] %s %s: NMSE %.3g vs fp32\n", weights, image, e);
      EXPECT_LE(e, 1e-3) << weights << " " << image;
      EXPECT_GT(e, 0.0) << "bf16 gave fp32's exact result: it did not run in bf16";
    }
}

TEST(Precision, MobileNetV2Bf16MatchesFp32OnRealWeightsAndFrame) {
  FS_REQUIRE_SHARED("weights/mobilenet_v2_imagenet.safetensors");
  if (!bf16_runs_here()) GTEST_SKIP() << "skipped: oneDNN has no bf16 kernels on this CPU (" << backbone_isa() << ")";
  const std::string camvid = fst::shared_dir() + "/data/camvid/CamVid/val/0016E5_07959.png";
  const std::string ycor = fst::shared_dir() + "/data/ycor-train/yamaha_v0/train/iid000300/rgb.jpg";
  if (!std::filesystem::exists(camvid)) GTEST_SKIP() << "skipped: CamVid frame absent";
  for (const std::string& frame : {camvid, ycor}) {
    if (!std::filesystem::exists(frame)) {
      std::cout << "(" << frame << " absent: not checked)\n";
      continue;
    }
    cv::Mat bgr = resize_square(cv::imread(frame), 512);
    for (int layer : {-1, 18}) {
      MobileNetV2 f32(shared_path, layer, Precision::F32), bf16(shared_path, layer, Precision::BF16);
      const FeatureMap a = f32.extract(view_of(bgr, PixelFormat::BGR8)), b = bf16.extract(view_of(bgr, PixelFormat::BGR8));
      ASSERT_EQ(a.data.size(), b.data.size());
      const double e = fst::nmse(b.data.data(), a.data.data(), a.data.size());
      std::printf("[bf16] mobilenetv2 layer %d, %s 512^2: NMSE %.3g vs fp32\n", layer, frame.substr(frame.rfind("/data/") + 6).c_str(), e);
      EXPECT_LE(e, 1e-3);
      EXPECT_GT(e, 0.0);
    }
  }
}

TEST(Precision, MobileNetV2SameFeaturesForEveryThreadCount) {
  // The pipeline's labels must not depend on --threads or on the stage overlap (which gives the
  // backbone one core fewer): the oneDNN forward has to be bitwise the same for 1 and 2 threads.
  cv::Mat img = fixture_image("image_72x88.npy");
  for (Precision p : {Precision::F32, Precision::BF16}) {
    if (p == Precision::BF16 && !bf16_runs_here()) continue;
    MobileNetV2 m(kFix + "mnv2_w035.safetensors", -1, p);
    const int before = omp_get_max_threads();
    omp_set_num_threads(1);
    const std::vector<float> one = m.extract(view_of(img, PixelFormat::RGB8)).data;
    omp_set_num_threads(2);
    const std::vector<float> two = m.extract(view_of(img, PixelFormat::RGB8)).data;
    omp_set_num_threads(before);
    EXPECT_EQ(one, two) << precision_name(p);
  }
}

TEST(SafeTensors, F16AndBF16Conversion) {
  EXPECT_EQ(half_to_float(0x3c00), 1.0f);
  EXPECT_EQ(half_to_float(0xc000), -2.0f);
  EXPECT_EQ(half_to_float(0x0001), std::ldexp(1.0f, -24));  // smallest subnormal
  EXPECT_EQ(half_to_float(0x7bff), 65504.0f);
  EXPECT_TRUE(std::isinf(half_to_float(0x7c00)));
  const std::string data("\x80\x3f\x00\xc0", 4);  // BF16 1.0, -2.0
  nlohmann::json h = {{"t", {{"dtype", "BF16"}, {"shape", {2}}, {"data_offsets", {0, 4}}}}};
  const std::string b = bytes_of(h, data);
  SafeTensors st(reinterpret_cast<const std::uint8_t*>(b.data()), b.size(), "x");
  EXPECT_EQ(st.load("t", {2}), (std::vector<float>{1.0f, -2.0f}));
}

TEST(SafeTensors, MalformedFilesAreRefusedWithTheReason) {
  const std::string data(16, '\0');
  auto t = [](const char* dt, std::vector<int> shape, std::vector<std::uint64_t> off) {
    return nlohmann::json{{"dtype", dt}, {"shape", shape}, {"data_offsets", off}};
  };
  expect_bad(std::string("\x05\x00\x00", 3), "truncated");
  {
    std::string b(8, '\0');
    const std::uint64_t n = 1000;
    std::memcpy(&b[0], &n, 8);
    expect_bad(b + "{}", "past the end");
  }
  {
    std::string b(8, '\0');
    const std::uint64_t n = 5;
    std::memcpy(&b[0], &n, 8);
    expect_bad(b + "{nope", "not valid JSON");
  }
  expect_bad(bytes_of(nlohmann::json::array({1, 2}), data), "not a JSON object");
  expect_bad(bytes_of({{"a", t("F32", {4}, {8, 24})}}, data), "outside");
  expect_bad(bytes_of({{"a", t("F32", {2}, {0, 12})}}, data), "needs 8");
  expect_bad(bytes_of({{"a", t("F32", {2}, {0, 8})}, {"b", t("F32", {2}, {4, 12})}}, data), "overlap");
  expect_bad(bytes_of({{"a", t("Q4", {2}, {0, 8})}}, data), "unsupported dtype");
  expect_bad(bytes_of({{"a", {{"dtype", "F32"}}}}, data), "lacks");
  expect_bad(bytes_of({{"a", t("F32", {-2}, {0, 8})}}, data), "negative");
  // Valid file, strict loading errors.
  const std::string good = bytes_of({{"a", t("F32", {2, 2}, {0, 16})}}, data);
  SafeTensors st(reinterpret_cast<const std::uint8_t*>(good.data()), good.size(), "x.safetensors");
  try {
    st.load("a", {4});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("shape [2, 2], expected [4]"), std::string::npos) << e.what();
  }
  EXPECT_THROW(st.load("missing", {1}), Error);
}

TEST(SafeTensors, WrongArchitectureAndTruncatedFilesAreRefused) {
  EXPECT_THROW(DinoV2(kFix + "mnv2_w035.safetensors", -1), Error);
  EXPECT_THROW(MobileNetV2(kFix + "dinov2_reg4.safetensors", -1), Error);
  fst::TempDir t;
  std::string bytes;
  {
    std::ifstream in(kFix + "dinov2_reg4.safetensors", std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  std::ofstream(t / "cut.safetensors", std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size() / 2));
  try {
    DinoV2 m(t / "cut.safetensors", -1);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.file(), t / "cut.safetensors");
    EXPECT_EQ(e.kind(), ErrorKind::Weights);
  }
  try {
    make_backbone(BackboneOptions{"dinov2", t / "none.safetensors", -1});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("dinov2-with-registers-base"), std::string::npos) << e.what();
  }
}

TEST(SafeTensors, UnknownExtraTensorsAreReported) {
  // A DINOv2 checkpoint with one tensor too many.
  fst::TempDir t;
  std::string bytes;
  {
    std::ifstream in(kFix + "dinov2_reg4.safetensors", std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  std::uint64_t n;
  std::memcpy(&n, bytes.data(), 8);
  nlohmann::json h = nlohmann::json::parse(bytes.substr(8, n));
  std::string data = bytes.substr(8 + n);
  h["pooler.dense.weight"] = {{"dtype", "F32"}, {"shape", {1}}, {"data_offsets", {data.size(), data.size() + 4}}};
  data.append(4, '\0');
  const std::string b = bytes_of(h, data);
  std::ofstream(t / "extra.safetensors", std::ios::binary).write(b.data(), static_cast<std::streamsize>(b.size()));
  try {
    DinoV2 m(t / "extra.safetensors", -1);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("pooler.dense.weight"), std::string::npos) << e.what();
  }
}

TEST(Bicubic, AntialiasIdentityAndConstant) {
  std::vector<float> g = fst::random_floats(4 * 4 * 3, 1);
  EXPECT_EQ(resize_bicubic_aa(g.data(), 4, 4, 3, 4, 4), g);  // same size: exact identity
  std::vector<float> c(16, 2.5f);
  for (float v : resize_bicubic_aa(c.data(), 4, 4, 1, 7, 3)) EXPECT_NEAR(v, 2.5f, 1e-6);  // taps sum to 1
}

// The vectorised elementwise kernels against libm on seeded random input.
TEST(VecMath, ExpMatchesLibm) {
  std::vector<float> x = fst::random_floats(100003, 7, -87.0f, 88.0f);
  for (float v : {0.0f, -1e-8f, 1e-8f, -87.0f, 88.0f, 0.5f * 0.693147f, -0.5f * 0.693147f}) x.push_back(v);
  std::vector<float> y(x.size());
  exp_array(x.data(), y.data(), x.size());
  double worst = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double ref = std::exp(static_cast<double>(x[i]));
    worst = std::max(worst, std::fabs(y[i] - ref) / ref);
  }
  EXPECT_LT(worst, 3e-7) << "max relative error of exp";
}

// Every row kernel softmax_numerators may dispatch to, against a double-precision softmax; row
// lengths on and off the vector widths (the masked tails), padding past n untouched.
using SoftmaxRows = std::function<void(int rows, int n, std::size_t ld, float* x, float* inv)>;
void expect_softmax_rows_match_naive(const SoftmaxRows& kernel, const char* name) {
  for (const int n : {1, 5, 8, 15, 16, 17, 33, 1374}) {
    const int rows = 7;
    const std::size_t ld = static_cast<std::size_t>(n) + 26;
    std::vector<float> x = fst::random_floats(rows * ld, 10 + static_cast<unsigned>(n), -30.0f, 30.0f), ref(x);
    std::vector<float> inv(rows);
    kernel(rows, n, ld, x.data(), inv.data());
    for (int r = 0; r < rows; ++r) {
      const float* in = ref.data() + static_cast<std::size_t>(r) * ld;
      double mx = in[0], z = 0;
      for (int j = 1; j < n; ++j) mx = std::max(mx, static_cast<double>(in[j]));
      for (int j = 0; j < n; ++j) z += std::exp(in[j] - mx);
      std::vector<float> p(static_cast<std::size_t>(n)), want(static_cast<std::size_t>(n));
      for (int j = 0; j < n; ++j) {
        p[static_cast<std::size_t>(j)] = x[static_cast<std::size_t>(r) * ld + j] * inv[static_cast<std::size_t>(r)];
        want[static_cast<std::size_t>(j)] = static_cast<float>(std::exp(in[j] - mx) / z);
      }
      EXPECT_LT(fst::nmse(p.data(), want.data(), static_cast<std::size_t>(n)), 1e-12) << name << " n " << n << " row " << r;
      for (std::size_t j = static_cast<std::size_t>(n); j < ld; ++j)
        EXPECT_EQ(x[static_cast<std::size_t>(r) * ld + j], ref[static_cast<std::size_t>(r) * ld + j]) << name << " padding";
    }
  }
}

TEST(VecMath, SoftmaxNumeratorsMatchNaive) {
  expect_softmax_rows_match_naive(softmax_numerators, "dispatched");
#if defined(__x86_64__)
  auto rows_of = [](float (*row_max)(const float*, int), float (*exp_row)(float*, int, float)) {
    return [=](int rows, int n, std::size_t ld, float* x, float* inv) {
      for (int r = 0; r < rows; ++r) {
        float* v = x + static_cast<std::size_t>(r) * ld;
        inv[r] = exp_row(v, n, row_max(v, n));
      }
    };
  };
  if (simd_avx512_available()) expect_softmax_rows_match_naive(rows_of(row_max_avx512, exp_shifted_row_avx512), "avx512");
  else std::printf("[ skipped  ] the AVX-512 softmax rows: this CPU has no AVX-512F\n");
  if (simd_avx2_available())
    expect_softmax_rows_match_naive(rows_of(row_max_avx2, exp_shifted_row_avx2), "avx2");
  else std::printf("[ skipped  ] the AVX2 softmax rows: this CPU has no AVX2 + FMA\n");
#endif
}

TEST(VecMath, LayerNormRowMatchesDoubleReference) {
  const int n = 773;  // not a multiple of the 16 lanes
  std::vector<float> x = fst::random_floats(n, 11, -4.0f, 9.0f), g = fst::random_floats(n, 12), b = fst::random_floats(n, 13);
  std::vector<float> y(n), want(n);
  layer_norm_row(x.data(), n, g.data(), b.data(), 1e-6f, y.data());
  double m = 0, v = 0;
  for (float e : x) m += e;
  m /= n;
  for (float e : x) v += (e - m) * (e - m);
  v /= n;
  for (int c = 0; c < n; ++c) want[c] = static_cast<float>((x[c] - m) / std::sqrt(v + 1e-6) * g[c] + b[c]);
  EXPECT_LT(fst::nmse(y.data(), want.data(), static_cast<std::size_t>(n)), 1e-12);
  layer_norm_row(x.data(), n, g.data(), b.data(), 1e-6f, x.data());  // in place
  EXPECT_LT(fst::nmse(x.data(), want.data(), static_cast<std::size_t>(n)), 1e-12);
}

// Multi-head attention (every kernel set) against a naive double-precision softmax(QK^T/8)V.
namespace {
std::vector<float> naive_attention(int T, int D, const std::vector<float>& qkv) {
  std::vector<float> out(static_cast<std::size_t>(T) * D);
  const std::size_t ld = 3 * static_cast<std::size_t>(D);
  std::vector<double> p(static_cast<std::size_t>(T));
  for (int h = 0; h < D / 64; ++h)
    for (int i = 0; i < T; ++i) {
      double mx = -1e300, z = 0;
      for (int j = 0; j < T; ++j) {
        double dot = 0;
        for (int c = 0; c < 64; ++c) dot += static_cast<double>(qkv[i * ld + h * 64 + c]) * qkv[j * ld + D + h * 64 + c];
        p[j] = dot / 8.0;
        mx = std::max(mx, p[j]);
      }
      for (int j = 0; j < T; ++j) z += (p[j] = std::exp(p[j] - mx));
      for (int c = 0; c < 64; ++c) {
        double acc = 0;
        for (int j = 0; j < T; ++j) acc += p[j] * qkv[j * ld + 2 * D + h * 64 + c];
        out[static_cast<std::size_t>(i) * D + h * 64 + c] = static_cast<float>(acc / z);
      }
    }
  return out;
}
}  // namespace

TEST(Attention, EveryKernelMatchesNaive) {
  std::vector<AttentionKernel> kernels = {AttentionKernel::Blas};
  if (simd_avx2_available()) kernels.push_back(AttentionKernel::Avx2);
  else std::cout << "(this CPU has no AVX2+FMA: that kernel set is not checked)\n";
  if (simd_avx512_available()) kernels.push_back(AttentionKernel::Avx512);
  else std::cout << "(this CPU has no AVX-512: that kernel set is not checked)\n";
  AttentionWorkspace ws;  // reused across sizes, as the forward reuses it across layers
  // Token counts around the 32-key tiles, the 12/6-row tiles and the 128-query blocks; a large
  // spread of logits checks the max shift (a shift by the padding keys' 0 would underflow).
  for (int T : {1, 5, 31, 32, 33, 130, 300})
    for (int D : {64, 192})
      for (float spread : {1.0f, 40.0f}) {
        std::vector<float> qkv = fst::random_floats(static_cast<std::size_t>(T) * 3 * D, static_cast<unsigned>(T * D), -spread, spread);
        for (std::size_t i = 0; i < qkv.size(); ++i)
          if (i % (3 * static_cast<std::size_t>(D)) >= 2 * static_cast<std::size_t>(D)) qkv[i] /= spread;  // values stay O(1)
        const std::vector<float> want = naive_attention(T, D, qkv);
        for (AttentionKernel k : kernels) {
          std::vector<float> got(want.size(), -1.0f);
          attention(T, D, qkv.data(), got.data(), ws, k);
          EXPECT_LT(fst::nmse(got.data(), want.data(), want.size()), 1e-10)
              << "T " << T << " D " << D << " spread " << spread << " kernel " << static_cast<int>(k);
        }
      }
}

TEST(Attention, LogitsFarBelowZeroDoNotUnderflow) {
  // Every logit is about -1000: a softmax shifted by anything but the row's own maximum (e.g. by
  // the zero scores of the padding keys past T) would flush every weight to 0 and return NaN.
  const int T = 37, D = 64;
  std::vector<float> qkv = fst::random_floats(static_cast<std::size_t>(T) * 3 * D, 5, -0.1f, 0.1f);
  for (int t = 0; t < T; ++t)
    for (int c = 0; c < D; ++c) {
      qkv[static_cast<std::size_t>(t) * 3 * D + c] -= 10.0f;     // q ~ -10
      qkv[static_cast<std::size_t>(t) * 3 * D + D + c] += 12.5f;  // k ~ 12.5: q.k / 8 ~ -1000
    }
  const std::vector<float> want = naive_attention(T, D, qkv);
  AttentionWorkspace ws;
  for (AttentionKernel k : {AttentionKernel::Blas, AttentionKernel::Avx2, AttentionKernel::Avx512}) {
    std::vector<float> got(want.size());
    attention(T, D, qkv.data(), got.data(), ws, k);
    for (float v : got) ASSERT_TRUE(std::isfinite(v));
    EXPECT_LT(fst::nmse(got.data(), want.data(), want.size()), 1e-8);
  }
}

TEST(Attention, OneDnnBf16MatchesNaive) {
  if (!bf16_runs_here()) GTEST_SKIP() << "skipped: oneDNN has no bf16 kernels on this CPU (" << backbone_isa() << ")";
  dnn::Attention att;  // reused across sizes, as the forward reuses it across frames
  for (int T : {1, 5, 63, 64, 65, 130, 300})
    for (int D : {64, 192}) {
      std::vector<float> qkv = fst::random_floats(static_cast<std::size_t>(T) * 3 * D, static_cast<unsigned>(T + D), -3.0f, 3.0f);
      std::vector<std::uint16_t> q16(qkv.size());
      dnn::to_bf16(qkv.size(), qkv.data(), q16.data());
      for (std::size_t i = 0; i < qkv.size(); ++i) {  // the reference sees the same bf16 inputs
        const std::uint32_t u = static_cast<std::uint32_t>(q16[i]) << 16;
        std::memcpy(&qkv[i], &u, 4);
      }
      const std::vector<float> want = naive_attention(T, D, qkv);
      std::vector<std::uint16_t> out(want.size(), 0);
      att.run(T, D, q16.data(), out.data());
      std::vector<float> got(out.size());
      for (std::size_t i = 0; i < out.size(); ++i) {
        const std::uint32_t u = static_cast<std::uint32_t>(out[i]) << 16;
        std::memcpy(&got[i], &u, 4);
      }
      EXPECT_LT(fst::nmse(got.data(), want.data(), want.size()), 1e-4) << "T " << T << " D " << D;
    }
}

TEST(ImageTensor, TableGivesThePerPixelFormulaInEveryFormat) {
  // The backbones' input: (v / 255 - mean) / std per channel, R G B planes. The table must give
  // those floats bit for bit, from BGR, RGB and gray pixels and with a padded row stride.
  const int W = 37, H = 5;
  const float mean[3] = {0.485f, 0.456f, 0.406f}, stdev[3] = {0.229f, 0.224f, 0.225f};
  std::vector<std::uint8_t> px(static_cast<std::size_t>(H) * (W * 3 + 7));
  for (std::size_t i = 0; i < px.size(); ++i) px[i] = static_cast<std::uint8_t>((i * 97 + 13) % 256);
  for (PixelFormat f : {PixelFormat::BGR8, PixelFormat::RGB8, PixelFormat::GRAY8}) {
    ImageView v;
    v.data = px.data();
    v.width = W;
    v.height = H;
    v.format = f;
    v.stride = static_cast<std::size_t>(W * v.channels() + 7);
    const std::vector<float> got = image_to_chw(v, mean, stdev);
    ASSERT_EQ(got.size(), static_cast<std::size_t>(3 * W * H));
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x)
        for (int c = 0; c < 3; ++c) {  // c: R, G, B
          const std::uint8_t* p = px.data() + static_cast<std::size_t>(y) * v.stride + static_cast<std::size_t>(x * v.channels());
          const std::uint8_t b = f == PixelFormat::GRAY8 ? p[0] : f == PixelFormat::BGR8 ? p[2 - c] : p[c];
          const float want = (static_cast<float>(b) / 255.0f - mean[c]) / stdev[c];
          ASSERT_EQ(want, got[static_cast<std::size_t>(c) * W * H + static_cast<std::size_t>(y) * W + x]) << "format " << static_cast<int>(f);
        }
  }
  ImageView empty;
  EXPECT_THROW(image_to_chw(empty, mean, stdev), Error);
}
