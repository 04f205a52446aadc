// Frames of a video for annotation, decoded through GStreamer
// (uridecodebin, so any file or URI GStreamer plays) and written as PNGs.
#pragma once

#include <functional>
#include <set>
#include <string>
#include <vector>

namespace aam::annotate {

// What to extract: every `every`-th frame (0 = one frame a second of
// video, from its frame rate; 25 when the rate is unknown), or exactly the
// frames in `picked` (numbered from 0) when it is not empty.
struct FrameSelection {
  int every = 0;
  std::set<int> picked;
};

struct ExtractionResult {
  std::vector<std::string> written;  // file names added to the folder
  int frames_decoded = 0;            // frames seen (up to the last one needed)
  int every = 0;                     // the step used (0 for a picked list)
  double fps = 0;                    // the stream's frame rate, 0 when unknown
};

// The URI of a video argument: a URI as it is, a path as a file:// URI.
// Throws aam::Error for a path that is not a regular file.
std::string VideoUri(const std::string& video);

// The default folder for a video's frames: "<video without extension>.frames"
// beside a local file, "./<last path component>.frames" for another URI.
std::string DefaultFramesFolder(const std::string& video);

// Decodes the video and writes the selected frames to
// `folder`/frame_NNNNN.png (NNNNN = the frame's number in the video), each
// atomically; a frame whose file exists is kept, not rewritten (it may be
// annotated). Throws aam::Error naming the video when it cannot be decoded
// (nothing is written then). Call gst_init first.
ExtractionResult ExtractFrames(const std::string& video, const std::string& folder, const FrameSelection& selection);

// The file name frame `index` gets.
std::string FrameFileName(int index);

}  // namespace aam::annotate
