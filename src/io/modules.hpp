#pragma once
// Parts of Frontier-Seg that link heavy libraries live in shared objects of their own, next to
// libfrontier_seg, and are loaded the first time a run needs them: the OpenCV module
// (opencv_module.hpp: imgcodecs, videoio, ximgproc — ~240 libraries, 0.19 s) and video-file
// decoding (video_source.hpp: FFmpeg — ~120 libraries, 0.06 s). A run on PNG / JPEG frames or a
// bag starts in ~0.02 s of dynamic loading instead of 0.21 s.
#include <string>

namespace frontier_seg {

/// `symbol` of the module `file` (e.g. "libfrontier_seg_video.so"), loaded once (thread-safe) from
/// the folder of libfrontier_seg, else the loader's search path. Throws Error(Input) naming the
/// module and `needed_for` when it cannot be loaded or lacks the symbol.
void* module_symbol(const std::string& file, const char* symbol, const std::string& needed_for);

}  // namespace frontier_seg
