#include "common/threads.hpp"

#include <omp.h>
#include <sched.h>

#include <algorithm>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>
#include <thread>

extern "C" void openblas_set_num_threads(int);
extern "C" int openblas_get_num_threads(void);

namespace frontier_seg {

static int g_threads = 0;

namespace {
// The first two numbers of a file ("max" reads as -1); false when it cannot be read.
bool read_two(const std::string& path, long long& a, long long& b) {
  std::ifstream in(path);
  std::string sa, sb;
  if (!(in >> sa)) return false;
  if (!(in >> sb)) sb = "";
  try {
    a = sa == "max" ? -1 : std::stoll(sa);
    b = sb.empty() ? 0 : std::stoll(sb);
  } catch (const std::exception&) {
    return false;
  }
  return true;
}
int quota_cpus(long long quota, long long period) {
  return quota > 0 && period > 0 ? static_cast<int>((quota + period - 1) / period) : 0;
}
}  // namespace

int cgroup_cpu_quota(const std::string& root) {
  // Docker's --cpus and a Kubernetes CPU limit leave the affinity alone and set a quota: a process
  // that starts a thread per CPU it sees gets throttled. The cgroup path of /proc/self/cgroup and
  // every parent up to the mount (a limit above ours applies too), then the mount's own files (v1
  // without a cgroup namespace shows the host's path inside a container).
  std::ifstream cg(root + "/proc/self/cgroup");
  int best = 0;
  auto take = [&](int q) {
    if (q > 0 && (best == 0 || q < best)) best = q;
  };
  std::string line;
  while (std::getline(cg, line)) {
    const std::size_t c1 = line.find(':'), c2 = c1 == std::string::npos ? c1 : line.find(':', c1 + 1);
    if (c2 == std::string::npos) continue;
    const std::string controllers = line.substr(c1 + 1, c2 - c1 - 1);
    std::string path = line.substr(c2 + 1);
    std::vector<std::pair<std::string, std::string>> mounts;  // (directory, file) per layout
    if (controllers.empty()) {
      mounts.push_back({root + "/sys/fs/cgroup", "cpu.max"});
    } else {
      bool cpu = false;
      for (std::size_t a = 0; a <= controllers.size();) {
        const std::size_t b = std::min(controllers.find(',', a), controllers.size());
        cpu = cpu || controllers.substr(a, b - a) == "cpu";
        a = b + 1;
      }
      if (!cpu) continue;
      for (const char* dir : {"/sys/fs/cgroup/cpu", "/sys/fs/cgroup/cpu,cpuacct", "/sys/fs/cgroup/cpuacct,cpu"})
        mounts.push_back({root + dir, ""});
    }
    for (const auto& [dir, v2file] : mounts) {
      std::string p = path;
      while (true) {
        const std::string at = dir + (p == "/" ? "" : p);
        long long q = 0, per = 0, second = 0;  // v2: "quota period" in one file; v1: one number per file
        if (!v2file.empty() ? read_two(at + "/" + v2file, q, per)
                            : read_two(at + "/cpu.cfs_quota_us", q, second) && read_two(at + "/cpu.cfs_period_us", per, second))
          take(quota_cpus(q, per));
        if (p.empty() || p == "/") break;
        const std::size_t slash = p.rfind('/');
        p = slash == 0 || slash == std::string::npos ? "/" : p.substr(0, slash);
      }
    }
  }
  return best;
}

namespace {
// The machine's CPUs, at most the cgroup quota (read once: it is a few small files).
int node_cores() {
  static const int quota = cgroup_cpu_quota();
  const int n = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  return quota > 0 ? std::min(n, quota) : n;
}
}  // namespace

int available_cores() {
  // A robot's perception process is often pinned (taskset, a cpuset, a container's --cpuset-cpus):
  // hardware_concurrency() counts the machine's CPUs, so --threads 0 ran 2 threads on 1 allowed CPU.
  cpu_set_t set;
  CPU_ZERO(&set);
  const int affinity = sched_getaffinity(0, sizeof(set), &set) == 0 ? CPU_COUNT(&set) : 0;
  return affinity > 0 ? std::min(affinity, node_cores()) : node_cores();
}

int rank_share(int ranks_on_node) {
  // A launcher that bound this rank to fewer cores (OpenMPI binds small jobs to one core each) has
  // chosen its share already.
  return std::max(1, std::min(available_cores(), node_cores() / std::max(1, ranks_on_node)));
}

int set_threads(int threads) {
  const int cores = available_cores();
  const int n = threads > 0 ? threads : cores;
  openblas_set_num_threads(n);
  omp_set_num_threads(n);
  no_dynamic_teams();
  // OpenCV runs its parallel_for on top of our OpenMP/BLAS work only in stages that use neither.
  // Capped at the cores: Debian's OpenCV runs on TBB, which prints a warning to stderr for more
  // workers than the CPUs it may use (the library never prints) — and on one allowed CPU for any
  // worker at all, so one thread is OpenCV's sequential mode (0).
  const int cv_threads = std::min(n, cores);
  cv::setNumThreads(cv_threads > 1 ? cv_threads : 0);
  g_threads = n;
  return n;
}

ThreadShare::ThreadShare(int n) : omp_before_(omp_get_max_threads()), blas_before_(openblas_get_num_threads()) {
  // OpenBLAS's OpenMP build takes the caller's OpenMP thread count but keeps a global copy, so set
  // both, and put both back as they were.
  omp_set_num_threads(n);
  openblas_set_num_threads(n);
  no_dynamic_teams();  // a helper thread starts with the environment's OpenMP settings
}

ThreadShare::~ThreadShare() {
  omp_set_num_threads(omp_before_);
  openblas_set_num_threads(blas_before_);
}

void no_dynamic_teams() {
  // oneDNN plans a primitive's work for omp_get_max_threads() threads; a dynamic team
  // (OMP_DYNAMIC=true) smaller than that leaves part of the work undone.
  omp_set_dynamic(0);
}

int current_threads() {
  // Before any set_threads() (a library user who manages threads): what OpenMP will use, which
  // honours OMP_NUM_THREADS.
  if (g_threads == 0) return std::max(1, omp_get_max_threads());
  return g_threads;
}

}  // namespace frontier_seg
