#include "common/memory.hpp"

#include <fstream>
#include <sstream>
#include <string>

namespace frontier_seg {

double peak_rss_mib() {
  std::ifstream f("/proc/self/status");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("VmHWM:", 0) != 0) continue;
    std::istringstream s(line.substr(6));
    double kb = -1;
    s >> kb;
    return kb < 0 ? -1 : kb / 1024.0;
  }
  return -1;
}

}  // namespace frontier_seg
