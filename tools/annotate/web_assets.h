// The page's files, embedded into aam-annotate at build time
// (embed_web.py), so the served page is always the one the binary was
// built with and needs nothing installed beside it.
#pragma once

#include <cstddef>

namespace aam::annotate {

struct WebAsset {
  const char* name;          // "index.html", "app.js", "style.css"
  const char* content_type;
  const unsigned char* data;
  std::size_t size;
};

extern const WebAsset kWebAssets[];
extern const std::size_t kNumWebAssets;

}  // namespace aam::annotate
