// ResolveModelPath: short model names (aamtrack model=face, aam-fit --model
// face) to the models directory of the running build or installation.
#include <dlfcn.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "aam/error.h"
#include "aam/model.h"
#include "model_data.h"

namespace aam {
namespace {

namespace fs = std::filesystem;

bool IsRegularFile(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

// The file this code runs from: the plugin's .so when libaam is linked into
// it, else the executable.
std::string OwnBinary() {
  Dl_info info{};
  if (::dladdr(reinterpret_cast<void*>(&ResolveModelPath), &info) != 0 && info.dli_fname != nullptr &&
      std::string(info.dli_fname).find(".so") != std::string::npos)
    return info.dli_fname;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : exe.string();
}

// Where NAME.aam is looked for, in order: $AAM_MODEL_PATH (':'-separated),
// then the source tree's models/ for a binary of this build tree, else the
// installed <datadir>/aamtrack/models (found relative to the binary, so a
// moved or --destdir-staged tree works, then at the configured prefix).
std::vector<std::string> ModelDirectories() {
  std::vector<std::string> dirs;
  if (const char* env = std::getenv("AAM_MODEL_PATH")) {
    std::string list = env;
    size_t begin = 0;
    while (begin <= list.size()) {
      const size_t end = std::min(list.find(':', begin), list.size());
      if (end > begin) dirs.push_back(list.substr(begin, end - begin));
      begin = end + 1;
    }
  }
  std::error_code ec;
  const fs::path binary = fs::weakly_canonical(OwnBinary(), ec);
  const fs::path build_root = fs::weakly_canonical(AAM_BUILD_ROOT, ec);
  const std::string b = binary.string(), root = build_root.string() + "/";
  if (!b.empty() && b.compare(0, root.size(), root) == 0) {
    dirs.push_back(AAM_SOURCE_MODELS_DIR);
    return dirs;
  }
  fs::path up = binary.parent_path();
  for (int i = 0; i < 4 && !up.empty() && up != up.parent_path(); ++i, up = up.parent_path()) {
    const fs::path candidate = up / AAM_DATA_MODELS_SUBDIR;
    if (fs::is_directory(candidate, ec)) {
      dirs.push_back(candidate.string());
      break;
    }
  }
  dirs.push_back(AAM_INSTALLED_MODELS_DIR);
  return dirs;
}

}  // namespace

std::string ResolveModelPath(const std::string& name_or_path) {
  if (name_or_path.empty() || IsRegularFile(name_or_path) || !ModelNameProblem(name_or_path).empty() ||
      name_or_path.size() > 4 && name_or_path.compare(name_or_path.size() - 4, 4, ".aam") == 0)
    return name_or_path;
  const std::vector<std::string> dirs = ModelDirectories();
  std::string searched;
  for (const std::string& dir : dirs) {
    const std::string candidate = dir + "/" + name_or_path + ".aam";
    if (IsRegularFile(candidate)) return candidate;
    searched += (searched.empty() ? "" : ", ") + dir;
  }
  throw Error("model '" + name_or_path + "': no such file, and no " + name_or_path + ".aam in " + searched +
              " (give a path, or add a directory to AAM_MODEL_PATH)");
}

}  // namespace aam
