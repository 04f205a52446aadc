// The check every reader of libaam makes before it opens a file.
#pragma once

#include <filesystem>
#include <string>
#include <system_error>

#include "aam/error.h"

namespace aam::internal {

// Throws aam::Error unless `path` names a regular file (symbolic links
// followed): "<path>: no such file", "<path>: is a directory" or "<path>: is
// not a regular file (a FIFO)". It only stats the path: opening a FIFO would
// block until a writer appears, and reading a directory fails with a
// message that names neither.
inline void CheckRegularFile(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  if (fs::is_regular_file(status)) return;
  if (ec || !fs::exists(status)) throw Error(path + ": no such file");
  if (fs::is_directory(status)) throw Error(path + ": is a directory");
  const char* kind = fs::is_fifo(status)                                           ? " (a FIFO)"
                     : fs::is_socket(status)                                       ? " (a socket)"
                     : fs::is_character_file(status) || fs::is_block_file(status) ? " (a device)"
                                                                                   : "";
  throw Error(path + ": is not a regular file" + kind);
}

}  // namespace aam::internal
