#include "frontier_seg/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "clustering/assignment.hpp"
#include "frontier_seg/error.hpp"

namespace frontier_seg {

namespace {

// Maximum-weight assignment of rows to columns on the square matrix padded from k x c. Returns,
// per row, its column or -1.
std::vector<int> hungarian_max(int k, int c, const std::uint64_t* w) {
  const int n = std::max(k, c);
  std::uint64_t mx = 0;
  for (int i = 0; i < k * c; ++i) mx = std::max(mx, w[i]);
  // Minimise cost = max - w.
  std::vector<double> cost(static_cast<std::size_t>(n) * static_cast<std::size_t>(n), static_cast<double>(mx));
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < c; ++j)
      cost[static_cast<std::size_t>(i) * static_cast<std::size_t>(n) + static_cast<std::size_t>(j)] =
          static_cast<double>(mx - w[static_cast<std::size_t>(i) * static_cast<std::size_t>(c) + static_cast<std::size_t>(j)]);
  const std::vector<int> col = min_cost_assignment(n, cost.data());
  std::vector<int> out(static_cast<std::size_t>(k), -1);
  for (int i = 0; i < k; ++i) {
    const int j = col[static_cast<std::size_t>(i)];
    // A cluster with no overlap with its assigned class is effectively unmatched.
    if (j < c && w[static_cast<std::size_t>(i) * static_cast<std::size_t>(c) + static_cast<std::size_t>(j)] > 0) out[static_cast<std::size_t>(i)] = j;
  }
  return out;
}

// H(a|b) over a joint table; rows index `a` when rows_given == false.
void entropies(int k, int c, const std::uint64_t* joint, double& h_pred_given_gt, double& h_gt_given_pred,
               std::uint64_t& total) {
  total = 0;
  std::vector<double> rk(static_cast<std::size_t>(k), 0), rc(static_cast<std::size_t>(c), 0);
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < c; ++j) {
      const double v = static_cast<double>(joint[static_cast<std::size_t>(i) * c + j]);
      rk[static_cast<std::size_t>(i)] += v;
      rc[static_cast<std::size_t>(j)] += v;
      total += joint[static_cast<std::size_t>(i) * c + j];
    }
  h_pred_given_gt = h_gt_given_pred = 0;
  if (total == 0) return;
  const double n = static_cast<double>(total);
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < c; ++j) {
      const double v = static_cast<double>(joint[static_cast<std::size_t>(i) * c + j]);
      if (v == 0) continue;
      const double pij = v / n;
      h_pred_given_gt -= pij * std::log(v / rc[static_cast<std::size_t>(j)]);
      h_gt_given_pred -= pij * std::log(v / rk[static_cast<std::size_t>(i)]);
    }
}

void add_confusion(int k, int c, const std::uint64_t* joint, const std::vector<int>& map, std::vector<std::uint64_t>& conf) {
  for (int i = 0; i < k; ++i) {
    const int m = map[static_cast<std::size_t>(i)];
    for (int j = 0; j < c; ++j) {
      const std::uint64_t v = joint[static_cast<std::size_t>(i) * c + j];
      if (v) conf[static_cast<std::size_t>(j) * (c + 1) + static_cast<std::size_t>(m < 0 ? c : m)] += v;
    }
  }
}

void scores_from_confusion(const std::vector<std::string>& names, const std::vector<std::uint64_t>& conf, MetricsBlock& b) {
  const int c = static_cast<int>(names.size());
  b.confusion = conf;
  b.per_class.clear();
  double iou_sum = 0, acc_sum = 0;
  int present = 0;
  std::uint64_t tp_all = 0, total = 0;
  for (int g = 0; g < c; ++g) {
    std::uint64_t row = 0, col = 0;
    for (int p = 0; p <= c; ++p) row += conf[static_cast<std::size_t>(g) * (c + 1) + p];
    for (int h = 0; h < c; ++h) col += conf[static_cast<std::size_t>(h) * (c + 1) + g];
    const std::uint64_t tp = conf[static_cast<std::size_t>(g) * (c + 1) + g];
    ClassScore s;
    s.name = names[static_cast<std::size_t>(g)];
    s.pixels = row;
    const std::uint64_t uni = row + col - tp;
    s.iou = uni ? 100.0 * static_cast<double>(tp) / static_cast<double>(uni) : 0.0;
    s.acc = row ? 100.0 * static_cast<double>(tp) / static_cast<double>(row) : 0.0;
    if (row > 0) {
      iou_sum += s.iou;
      acc_sum += s.acc;
      ++present;
    }
    tp_all += tp;
    total += row;
    b.per_class.push_back(s);
  }
  b.mIoU = present ? iou_sum / present : 0;
  b.mAcc = present ? acc_sum / present : 0;
  b.pixAcc = total ? 100.0 * static_cast<double>(tp_all) / static_cast<double>(total) : 0;
}

}  // namespace

std::vector<int> match_clusters(int k, int c, const std::uint64_t* overlap, Matching matching) {
  if (matching == Matching::Hungarian) return hungarian_max(k, c, overlap);
  std::vector<int> out(static_cast<std::size_t>(k), -1);
  for (int i = 0; i < k; ++i) {
    std::uint64_t best = 0;
    for (int j = 0; j < c; ++j) {
      const std::uint64_t v = overlap[static_cast<std::size_t>(i) * c + j];
      if (v > best) {  // strict: ties keep the lowest class id
        best = v;
        out[static_cast<std::size_t>(i)] = j;
      }
    }
  }
  return out;
}

Evaluator::Evaluator(std::vector<std::string> class_names, Matching matching)
    : names_(std::move(class_names)), matching_(matching) {
  if (names_.empty()) throw Error(ErrorKind::InvalidArgument, "", "evaluation needs at least one class");
  const std::size_t c = names_.size();
  zs_confusion_.assign(c * (c + 1), 0);
}

void Evaluator::grow(int k) {
  if (k <= k_) return;
  const std::size_t c = names_.size();
  std::vector<std::uint64_t> j2(static_cast<std::size_t>(k) * c, 0), t2(static_cast<std::size_t>(k) * k, 0);
  for (int i = 0; i < k_; ++i) {
    std::copy(joint_.begin() + static_cast<std::ptrdiff_t>(i * c), joint_.begin() + static_cast<std::ptrdiff_t>((i + 1) * c),
              j2.begin() + static_cast<std::ptrdiff_t>(i * c));
    for (int j = 0; j < k_; ++j)
      t2[static_cast<std::size_t>(i) * k + j] = transitions_[static_cast<std::size_t>(i) * k_ + j];
  }
  joint_.swap(j2);
  transitions_.swap(t2);
  k_ = k;
}

void Evaluator::add_frame(std::size_t n, const std::uint16_t* pred, const std::int32_t* gt) {
  const int c = static_cast<int>(names_.size());
  int kmax = 0;
  for (std::size_t i = 0; i < n; ++i) {
    kmax = std::max(kmax, static_cast<int>(pred[i]) + 1);
    if (gt[i] >= c || gt[i] < -1) throw Error(ErrorKind::InvalidArgument, "", "ground-truth class id out of range");
  }
  grow(kmax);
  std::vector<std::uint64_t> frame(static_cast<std::size_t>(kmax) * c, 0);
  for (std::size_t i = 0; i < n; ++i)
    if (gt[i] >= 0) frame[static_cast<std::size_t>(pred[i]) * c + static_cast<std::size_t>(gt[i])]++;
  for (std::size_t i = 0; i < frame.size(); ++i) joint_[i] += frame[i];

  // Zero-shot: this frame's own mapping and entropies.
  std::vector<int> map = match_clusters(kmax, c, frame.data(), matching_);
  add_confusion(kmax, c, frame.data(), map, zs_confusion_);
  double ose, use;
  std::uint64_t tot;
  entropies(kmax, c, frame.data(), ose, use, tot);
  zs_ose_sum_ += ose * static_cast<double>(tot);
  zs_use_sum_ += use * static_cast<double>(tot);
  zs_pixels_ += tot;
  int used = 0;
  for (int i = 0; i < kmax; ++i) {
    std::uint64_t r = 0;
    for (int j = 0; j < c; ++j) r += frame[static_cast<std::size_t>(i) * c + j];
    used += r > 0;
  }
  zs_norm_k_ += (used > 1 ? std::log(static_cast<double>(used)) : 0.0) * static_cast<double>(tot);

  // Flicker against the previous frame where the ground truth did not change.
  if (prev_pred_.size() == n) {
    for (std::size_t i = 0; i < n; ++i) {
      if (gt[i] < 0 || gt[i] != prev_gt_[i]) continue;
      transitions_[static_cast<std::size_t>(prev_pred_[i]) * k_ + pred[i]]++;
      ++stable_pixels_;
      const int a = prev_pred_[i] < prev_zs_map_.size() ? prev_zs_map_[prev_pred_[i]] : -1;
      const int b = map[pred[i]];
      if (a != b || (a < 0 && prev_pred_[i] != pred[i])) ++zs_flicker_changed_;
    }
  }
  prev_pred_.assign(pred, pred + n);
  prev_gt_.assign(gt, gt + n);
  prev_zs_map_ = map;
  ++frames_;
}

std::vector<int> Evaluator::temporal_mapping() const {
  return match_clusters(k_, static_cast<int>(names_.size()), joint_.data(), matching_);
}

MetricsBlock Evaluator::temporal() const {
  const int c = static_cast<int>(names_.size());
  MetricsBlock b;
  std::vector<int> map = temporal_mapping();
  std::vector<std::uint64_t> conf(static_cast<std::size_t>(c) * (c + 1), 0);
  add_confusion(k_, c, joint_.data(), map, conf);
  scores_from_confusion(names_, conf, b);
  std::uint64_t tot;
  entropies(k_, c, joint_.data(), b.OSE, b.USE, tot);
  int used = 0;
  for (int i = 0; i < k_; ++i) {
    std::uint64_t r = 0;
    for (int j = 0; j < c; ++j) r += joint_[static_cast<std::size_t>(i) * c + j];
    used += r > 0;
  }
  b.OSE_norm = used > 1 ? b.OSE / std::log(static_cast<double>(used)) : 0;
  b.USE_norm = c > 1 ? b.USE / std::log(static_cast<double>(c)) : 0;
  std::uint64_t changed = 0;
  for (int i = 0; i < k_; ++i)
    for (int j = 0; j < k_; ++j) {
      const int a = map[static_cast<std::size_t>(i)], bb = map[static_cast<std::size_t>(j)];
      if (a != bb || (a < 0 && i != j)) changed += transitions_[static_cast<std::size_t>(i) * k_ + j];
    }
  b.flicker = stable_pixels_ ? static_cast<double>(changed) / static_cast<double>(stable_pixels_) : 0;
  return b;
}

MetricsBlock Evaluator::zeroshot() const {
  const int c = static_cast<int>(names_.size());
  MetricsBlock b;
  scores_from_confusion(names_, zs_confusion_, b);
  if (zs_pixels_) {
    const double n = static_cast<double>(zs_pixels_);
    b.OSE = zs_ose_sum_ / n;
    b.USE = zs_use_sum_ / n;
    const double logk = zs_norm_k_ / n;
    b.OSE_norm = logk > 0 ? b.OSE / logk : 0;
    b.USE_norm = c > 1 ? b.USE / std::log(static_cast<double>(c)) : 0;
  }
  b.flicker = stable_pixels_ ? static_cast<double>(zs_flicker_changed_) / static_cast<double>(stable_pixels_) : 0;
  return b;
}

}  // namespace frontier_seg
