#pragma once

namespace frontier_seg {

/// This process's peak resident set since it started (Linux VmHWM, in MiB), or -1 where the
/// kernel does not report it. Unlike getrusage's ru_maxrss, VmHWM starts afresh at exec, so a
/// process started by a large parent (fork copies the parent's resident pages) reports its own peak.
double peak_rss_mib();

}  // namespace frontier_seg
