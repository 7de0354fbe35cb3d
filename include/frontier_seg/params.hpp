#pragma once
/// @file params.hpp
/// Every tunable of the pipeline as plain structs with defaults. All of them are written into
/// run.json so a run can be reproduced from it. The defaults are the `default` preset (see
/// preset_params), so a library user gets what the command line runs.
#include <cstdint>
#include <string>
#include <vector>

namespace frontier_seg {

/// Preprocessing and SLICO superpixels (paper step 1).
struct SuperpixelParams {
  int size = 512;            ///< frames are resized to size x size pixels before anything else
  int region_size = 30;      ///< SLICO region size in pixels (~ (size/region_size)^2 superpixels)
  float blur_sigma = 0.7f;   ///< Gaussian blur of the CIELAB image, pixels
  int iterations = 10;       ///< SLICO iterations
  float ruler = 10.0f;       ///< SLIC compactness (ignored by SLICO's adaptive compactness)
  int min_element_percent = 25;  ///< connectivity enforcement: merge pieces smaller than this % of region_size^2
  /// true: our SLICO (same algorithm, 4-6x faster); false: OpenCV ximgproc's SLICO.
  bool fast_slico = true;
};

/// k-means (paper steps 4 and 5).
struct KMeansParams {
  int k = 50;                ///< clusters; capped at the number of points (with a warning)
  int n_init = 3;            ///< restarts with different k-means++ seeds; the lowest inertia wins
  int max_iter = 50;         ///< Lloyd iterations per restart
  float tol = 1e-4f;         ///< stop when the relative inertia change falls below this
  std::uint64_t seed = 0;    ///< fixes the result, whatever the thread count
  /// Candidates per new centre in greedy k-means++ (each the best of them by the potential it
  /// leaves); 0 = 2 + ln k, scikit-learn's; at most kMaxSeedingTrials (their distances are held).
  int seeding_trials = 0;
};
inline constexpr int kMaxSeedingTrials = 1024;

/// Region descriptors (paper step 3).
struct DescriptorParams {
  /// Weight of the register-attention read-out in the final descriptor (DINOv2 with registers).
  float register_weight = 0.25f;
  /// Weight of the CLS token in the final descriptor (backbones with a global token).
  float cls_weight = 0.1f;
  /// Softmax temperature of the register attention, as a multiple of sqrt(D).
  float attention_temperature = 1.0f;
  /// L2-normalise pooled features before blending and the final descriptor after, so k-means
  /// works on directions (cosine geometry), as is usual for self-supervised features.
  /// -1 = by backbone: on for learned backbones (dinov2, mobilenetv2), off for colour features whose
  /// magnitude (brightness, texture energy) carries meaning.
  int l2_normalize = -1;
  /// Weight of each part the backbone's features concatenate (Backbone::feature_blocks(); the
  /// MobileNetV2 hypercolumn: features.6, .13, .17), applied to the pooled features and the global
  /// token before the normalisation, so it sets each part's share of the distances. Empty: 1 each.
  /// Measured alternatives are in the README (Quality); the default keeps the parts equal.
  std::vector<float> layer_weights;
};

/// The temporal pipeline (paper steps 4-5) and run-wide settings.
struct PipelineParams {
  /// The named parameter set these values started from (see preset_params); recorded in run.json.
  std::string preset = "default";
  SuperpixelParams superpixels;
  DescriptorParams descriptors;
  int window = 100;          ///< frames per local-clustering window
  int k_local = 100;         ///< local k-means clusters per window
  int k_global = 50;         ///< global k-means clusters (also K of --per-frame)
  bool per_frame = false;    ///< cluster each frame alone into k_global clusters (non-temporal baseline)
  int n_init = 3;            ///< k-means restarts (local and global)
  /// Restarts of the global k-means (0 = n_init). The global stage clusters a few thousand merged
  /// descriptors, so extra restarts are cheap and make its result depend less on the seed
  /// (20 against 10: the largest 3-seed std of the quality benchmark 1.41 -> 1.01, YCOR's <= 0.6).
  int global_restarts = 20;
  /// Global k-means weights each merged segment by its pixel count, so the clusters follow the
  /// terrain's area rather than the number of fragments it was cut into.
  bool weight_by_pixels = true;
  /// Greedy k-means++ candidates per new centre in the local and global k-means (0 = 2 + ln k,
  /// scikit-learn's: 6 for K = 100, 5 for K = 50). A trade measured over 10 seeds (README,
  /// "Quality"): more candidates seed where the pixel mass is — 32 steady Seq05VD's Fence and
  /// raise RUGD by 1.1, but the three CamVid drives in a row lose their Bicyclist cluster (-1.6);
  /// 2 the reverse (RUGD -2.5). scikit-learn's count is the one that loses nowhere.
  int seeding_trials = 0;
  int max_iter = 50;         ///< k-means iterations
  std::uint64_t seed = 0;    ///< random seed of every k-means
  int threads = 0;           ///< threads for BLAS, OpenMP and OpenCV; 0 = every CPU this process may use (affinity, cgroup quota)
  /// Run a frame's SLICO on a helper thread (one core) while the backbone computes the same
  /// frame's features on the other threads. Both stages scale poorly over cores, so on 2 cores
  /// this is ~1.4x the throughput when they take similar time. -1 = by backbone
  /// (Backbone::overlaps_superpixels: on for color and mobilenetv2, off for dinov2, whose forward
  /// is 20x SLICO and wants every core); 0 off; 1 on.
  /// Needs >= 2 threads. Labels do not change for backbones whose output is independent of the
  /// thread count (color, mobilenetv2).
  int overlap_stages = -1;
};

/// The parameters of a named preset for a backbone ("color", "mobilenetv2", "dinov2"):
///  - "paper": the paper's text literally: masked average pooling of the backbone features (for
///    DINOv2 the register attention and the CLS blend), no further normalisation, no global token
///    for backbones that have none (the mean-feature token of mobilenetv2/color), unweighted k-means.
///  - "default": our best measured method (README, "Quality"; bench/quality.sh).
/// Fields a preset does not govern keep their struct defaults. Throws Error(InvalidArgument) for
/// another name.
PipelineParams preset_params(const std::string& preset, const std::string& backbone);

/// Throws frontier_seg::Error(InvalidArgument) naming the first parameter out of range.
void validate(const PipelineParams& p);

/// How the persistent global model follows the stream (see OnlineSegmenter).
struct OnlineParams {
  /// update "reservoir": merged segments kept for refitting the bank, the most recent whole
  /// windows up to this many segments (~10 windows of 10 frames). Bounds memory and per-window work.
  int reservoir = 5000;
  /// update "reservoir": pixel-weighted Lloyd iterations over the reservoir per window,
  /// warm-started from the bank.
  int refit_iterations = 5;
  /// A merged segment whose squared distance to its nearest centroid exceeds `novelty` times the
  /// bank's mean squared distance (over the segments it took in: all of them with "mean", the
  /// reservoir's otherwise) seeds new clusters, while fewer than K exist.
  float novelty = 2.5f;
  /// Share of the K centroids the first window may create; the rest stay free for terrain that
  /// appears later (0.9 against 1.0 with the running mean, 3 seeds: the 7 visible sets 34.27 vs
  /// 34.16, the concatenated streams camvid-all 35.7 vs 34.9 and ycor-all 31.4 vs 31.1).
  float initial_fraction = 0.9f;
  /// Windows a window's labels wait for: it is labelled by the bank after the next
  /// `commit_delay` windows have been taken in, so terrain that starts at its end is already
  /// clustered. Latency: 1 + commit_delay windows.
  int commit_delay = 1;
  /// When a window brings new terrain (segments beyond the novelty threshold) and the bank has
  /// no room for it, up to this many pairs of its clusters that cost least to merge (Ward's
  /// criterion, pixel-weighted) become one each, the heavier one's id kept and the other retired,
  /// and the new terrain gets new ids: at most K alive, more than K over a long stream (the
  /// largest label is run.json's online.ids_issued - 1). With update "mean" only (the masses
  /// weigh the merges). 0: a full bank takes no new terrain. 4
  /// against 0 (quality benchmark, 3 seeds, --window 10): the 7 visible sets 35.60 vs 34.23, the
  /// concatenated streams camvid-all 38.8 vs 35.7 and ycor-all 34.3 vs 31.2, with 55-101 ids
  /// issued; on the 7 sets that is what 65 ids without merges give (K 65: 35.61), on the streams
  /// +2.6 / +2.3 over it.
  int merges = 4;
  /// Greedy k-means++ candidates per new centre in the bank's own k-means (its opening on the
  /// first window, the new clusters of novel segments; 0 = 2 + ln k, scikit-learn's). 32 (quality
  /// benchmark, --window 10): RUGD 28.1 -> 29.6 over ten seeds, 0016E5 45.1 -> 44.7, Seq05VD
  /// 39.0 -> 38.9, the 7 visible sets 35.59 -> 36.07 (3 seeds); not the default: the opening's
  /// centres then sit on the first window's pixel mass and leave its outliers to the next window,
  /// where they open clusters of their own — a scene seen again keeps 89 % of its labels, not all
  /// (Online.RepeatedSceneKeepsItsLabelsAcrossWindows), and 0016E5, the set furthest below
  /// offline, falls.
  int seeding_trials = 0;
  /// How the bank's centroids follow the stream: "mean" (each centroid the running mean of every
  /// segment it took in) or "reservoir" (`refit_iterations` Lloyd iterations over the most recent
  /// `reservoir` segments every window).
  std::string update = "mean";
};

}  // namespace frontier_seg
