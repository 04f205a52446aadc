// aam-annotate's web server: a small JSON API over one annotated folder
// (list, read, write atomically with a version check, propose, suggest,
// extract video frames) and the page (index.html, app.js, style.css,
// embedded into the binary at build time). libsoup-3.0, bound to
// 127.0.0.1 only.
//
// API (all JSON; errors are {"error": "..."} with a 4xx/5xx status):
//   GET  /api/state                 folder, template, mesh, images, warnings
//   GET  /api/image/NAME            the image's bytes
//   GET  /api/annotation/NAME       {"points": [[x, y], ...] | null, "version", "error"}
//   PUT  /api/annotation/NAME       {"points": [[x, y], ...], "version": <the one read>}
//                                   -> {"version"}; 409 when the version is stale
//   GET  /api/proposal/NAME         {"points" | null, "source", "fit_error"}
//   GET  /api/suggest?count=K       {"images": [NAME, ...]}
//   POST /api/frames                {"frames": [N, ...]} (video input only)
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "frames.h"

namespace aam::annotate {

struct ServerOptions {
  std::string input;          // a folder of images, a video file or a URI
  std::string frames_folder;  // video: where frames go ("" = DefaultFramesFolder)
  FrameSelection selection;   // video: which frames
  bool selection_given = false;
  std::string model;          // seed model (path or short name), optional
  std::string template_path;  // .json, .asf or .pts, optional
  int port = -1;              // -1: 8765, or the next free one; 0: any free port
  std::size_t max_body_bytes = 4 << 20;
};

// Runs the server until SIGINT/SIGTERM; returns the exit status. Throws
// aam::Error (or tools::UsageError) for bad options or input.
int Serve(const ServerOptions& options);

extern const char* const kServeUsage;

}  // namespace aam::annotate
