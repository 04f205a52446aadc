#include "headless.h"

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <system_error>
#include <vector>

#include "aam/annotation_io.h"
#include "aam/error.h"
#include "aam/image_io.h"
#include "aam/model.h"
#include "proposer.h"
#include "tool_common.h"

namespace aam::annotate {

namespace fs = std::filesystem;
using tools::UsageError;

const char* const kProposeUsage =
    "usage: aam-annotate propose --annotated DIR [--model SEED.aam] --out NEW.pts NEW_IMAGE\n"
    "  Writes the proposed landmarks of NEW_IMAGE, given the annotated images in DIR\n"
    "  (each image with a .pts or .asf of the same stem beside it; DIR's other images\n"
    "  are ignored). The proposal is, best first: the interim model built from DIR\n"
    "  (two or more annotations) fitted from the flow proposal (or the seed's, or\n"
    "  found by a search), kept where the flow lost points when it fails its quality\n"
    "  test; Lucas-Kanade flow from the nearest annotated frames (by the number the\n"
    "  file name ends with, chained through the frames between; else the most alike\n"
    "  image); the seed model; the mean annotated shape.\n"
    "  --annotated DIR   the folder of annotated images (required)\n"
    "  --model SEED      a seed model with the annotations' point count, e.g. 'face'\n"
    "                    (the shipped IMM face model, 58 points); a path or short name\n"
    "  --out FILE        .pts (pixels) or .asf (relative, DIR's .asf topology), written\n"
    "                    to a temporary file and renamed: an existing FILE is replaced\n"
    "                    only by a complete proposal\n"
    "  Prints the source, the point count and the model's fit error. Exit status 0,\n"
    "  1 when nothing could be proposed or written, 2 for a usage or input error.\n";

const char* const kSuggestUsage =
    "usage: aam-annotate suggest --annotated DIR [--model SEED.aam] [--count K] FRAME...\n"
    "  Prints the K frames (default 1) of FRAME... (images, or directories of them) to\n"
    "  annotate next, most useful first, one path a line: those the current model (the\n"
    "  interim model built from DIR, else the seed) fits worst or whose fitted shapes\n"
    "  are farthest from the annotated ones; without a model, those farthest in frame\n"
    "  number from the annotated frames. Never an image already annotated in DIR.\n"
    "  Exit status 0, 1 on failure, 2 for a usage or input error.\n";

namespace {

// What a bad input file or directory is: said, and the exit status 2.
class InputError : public Error {
 public:
  explicit InputError(const std::string& what) : Error(what) {}
};

struct AnnotatedDir {
  std::vector<Annotated> annotated;
  std::vector<LandmarkInfo> topology;  // from the first .asf, or empty
};

// The annotated images of `dir`: each image with a .pts or .asf of the same
// stem beside it (.pts first). Point counts must agree.
AnnotatedDir LoadAnnotatedDir(const std::string& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) throw InputError("--annotated " + dir + ": no such directory");
  if (!fs::is_directory(dir, ec)) throw InputError("--annotated " + dir + ": is not a directory");
  AnnotatedDir result;
  std::vector<std::string> images;
  try {
    images = tools::ExpandImageInputs({dir});
  } catch (const Error&) {
    return result;  // no images at all: no annotations either (said by the caller)
  }
  for (const std::string& image : images) {
    const fs::path p(image);
    std::string annotation;
    for (const char* ext : {".pts", ".asf"}) {
      fs::path a = p;
      a.replace_extension(ext);
      if (fs::is_regular_file(a, ec)) {
        annotation = a.string();
        break;
      }
    }
    if (annotation.empty()) continue;
    const std::optional<ImageSize> size = PeekImageSize(image);
    int width = 0, height = 0;
    if (size) {
      width = size->width;
      height = size->height;
    } else {
      const cv::Mat m = aam::ReadImage(image);
      width = m.cols;
      height = m.rows;
    }
    Annotation a;
    try {
      a = ReadAnnotation(annotation, width, height);
    } catch (const Error& e) {
      throw InputError(e.what());
    }
    if (!result.annotated.empty() && a.points.cols() != result.annotated[0].shape.cols())
      throw InputError(annotation + ": has " + std::to_string(a.points.cols()) + " points, " +
                       result.annotated[0].image + "'s annotation has " +
                       std::to_string(result.annotated[0].shape.cols()));
    if (result.topology.empty() && !a.topology.empty()) result.topology = a.topology;
    result.annotated.push_back({image, a.points});
  }
  return result;
}

std::optional<Model> LoadSeed(const std::string& name, const AnnotatedDir& dir) {
  if (name.empty()) return std::nullopt;
  std::optional<Model> seed;
  try {
    seed = Model::Load(ResolveModelPath(name));
  } catch (const Error& e) {
    throw InputError(std::string("--model: ") + e.what());
  }
  if (!dir.annotated.empty() && seed->num_points() != dir.annotated[0].shape.cols())
    throw InputError("--model " + name + " has " + std::to_string(seed->num_points()) +
                     " points, the annotations in --annotated have " +
                     std::to_string(dir.annotated[0].shape.cols()));
  return seed;
}

// The proposer for `annotated` (the images of --annotated `dir`) with the
// seed model --model names, its interim model built. Throws InputError when
// there is neither an annotation nor a seed, or the annotations cannot build
// a model.
std::unique_ptr<Proposer> MakeProposer(const std::string& dir, const std::string& model_name,
                                       const AnnotatedDir& annotated) {
  std::optional<Model> seed = LoadSeed(model_name, annotated);
  if (annotated.annotated.empty() && !seed)
    throw InputError("--annotated " + dir +
                     ": no annotated images (an image with a .pts or .asf of the same stem "
                     "beside it); annotate one, or give a seed model with --model");
  auto proposer = std::make_unique<Proposer>(std::move(seed));
  try {
    proposer->Update(annotated.annotated);
  } catch (const Error& e) {
    throw InputError(e.what());
  }
  return proposer;
}

void CheckImage(const std::string& path) {
  try {
    tools::CheckRegularFile(path);
    if (!PeekImageSize(path)) aam::ReadImage(path);  // a format PeekImageSize does not read
  } catch (const Error& e) {
    throw InputError(e.what());
  }
}

// Writes the proposal under a temporary name in FILE's directory and
// renames it over FILE: a reader never sees a partial file, and a failure
// leaves an existing FILE as it was.
void WriteAtomically(const std::string& out, const Shape& shape, const AnnotatedDir& dir,
                     int width, int height) {
  const fs::path target(out);
  // (Appended piece by piece: GCC 12 warns falsely (-Wrestrict) on "." + string.)
  std::string name(1, '.');
  name += target.filename().string();
  name += ".aam-annotate-";
  name += std::to_string(getpid());
  const fs::path temp = target.parent_path() / name;
  try {
    if (target.extension() == ".asf") {
      Annotation a;
      a.points = shape;
      if (static_cast<Eigen::Index>(dir.topology.size()) == shape.cols()) a.topology = dir.topology;
      WriteAsf(temp.string(), a, width, height);
    } else {
      WritePts(temp.string(), shape);
    }
  } catch (...) {
    std::error_code ec;
    fs::remove(temp, ec);
    throw;
  }
  if (std::rename(temp.c_str(), target.c_str()) != 0) {
    const int err = errno;
    std::error_code ec;
    fs::remove(temp, ec);
    throw Error(out + ": cannot write: " + std::strerror(err));
  }
}

int Report(const char* sub, const std::exception& e, int status, const char* usage) {
  std::fprintf(stderr, "aam-annotate %s: error: %s\n", sub, e.what());
  if (dynamic_cast<const UsageError*>(&e) != nullptr) std::fprintf(stderr, "%s", usage);
  return status;
}

template <typename F>
int Guarded(const char* sub, const char* usage, F&& body) {
  try {
    return body();
  } catch (const UsageError& e) {
    return Report(sub, e, 2, usage);
  } catch (const InputError& e) {
    return Report(sub, e, 2, usage);
  } catch (const std::exception& e) {
    return Report(sub, e, 1, usage);
  }
}

}  // namespace

int RunPropose(int argc, char** argv) {
  return Guarded("propose", kProposeUsage, [&]() -> int {
    std::string dir, model_name, out, image;
    for (tools::ArgList args(argc, argv); args.Next();) {
      if (args.Is("--help") || args.Is("-h")) {
        std::printf("%s", kProposeUsage);
        return 0;
      } else if (args.Is("--annotated")) {
        dir = args.Value();
      } else if (args.Is("--model")) {
        model_name = args.Value();
      } else if (args.Is("--out")) {
        out = args.Value();
      } else if (args.IsOption()) {
        throw UsageError("unknown option " + args.arg());
      } else if (!image.empty()) {
        throw UsageError("one NEW_IMAGE at a time (got '" + image + "' and '" + args.arg() + "')");
      } else {
        image = args.arg();
      }
    }
    if (dir.empty()) throw UsageError("--annotated DIR is required");
    if (out.empty()) throw UsageError("--out FILE is required");
    if (image.empty()) throw UsageError("NEW_IMAGE is required");
    const std::string ext = fs::path(out).extension().string();
    if (ext != ".pts" && ext != ".asf")
      throw UsageError("--out " + out + ": expected a .pts or .asf file name");
    tools::CheckOutputDirectory("--out", out);
    std::error_code ec;
    if (fs::is_directory(out, ec)) throw UsageError("--out " + out + ": is a directory");
    if (fs::exists(out, ec) && fs::exists(image, ec) && fs::equivalent(out, image, ec))
      throw UsageError("--out " + out + " is NEW_IMAGE itself");
    CheckImage(image);

    const AnnotatedDir annotated = LoadAnnotatedDir(dir);
    const std::unique_ptr<Proposer> proposer_owner = MakeProposer(dir, model_name, annotated);
    Proposer& proposer = *proposer_owner;
    Proposal proposal;
    try {
      proposal = proposer.Propose(image);
    } catch (const Error& e) {
      throw InputError(e.what());
    }
    if (proposal.shape.cols() == 0) {
      std::fprintf(stderr, "aam-annotate propose: error: nothing to propose for %s (the seed model found no object)\n",
                   image.c_str());
      return 1;
    }
    const cv::Mat pixels = aam::ReadImage(image);
    WriteAtomically(out, proposal.shape, annotated, pixels.cols, pixels.rows);
    std::printf("%s: %d points from %s", out.c_str(), static_cast<int>(proposal.shape.cols()),
                ProposalSourceName(proposal.source));
    if (proposal.source == ProposalSource::kInterimModel || proposal.source == ProposalSource::kSeedModel)
      std::printf(", fit error %.5g", proposal.fit_error);
    std::printf("\n");
    return 0;
  });
}

int RunSuggest(int argc, char** argv) {
  return Guarded("suggest", kSuggestUsage, [&]() -> int {
    std::string dir, model_name;
    int count = 1;
    std::vector<std::string> inputs;
    for (tools::ArgList args(argc, argv); args.Next();) {
      if (args.Is("--help") || args.Is("-h")) {
        std::printf("%s", kSuggestUsage);
        return 0;
      } else if (args.Is("--annotated")) {
        dir = args.Value();
      } else if (args.Is("--model")) {
        model_name = args.Value();
      } else if (args.Is("--count")) {
        count = tools::ParseInt(args.arg(), args.Value(), 1, 100000);
      } else if (args.IsOption()) {
        throw UsageError("unknown option " + args.arg());
      } else {
        inputs.push_back(args.arg());
      }
    }
    if (dir.empty()) throw UsageError("--annotated DIR is required");
    if (inputs.empty()) throw UsageError("no FRAME given");
    std::vector<std::string> frames;
    try {
      frames = tools::ExpandImageInputs(inputs);
    } catch (const Error& e) {
      throw InputError(e.what());
    }
    for (const std::string& f : frames) CheckImage(f);
    const AnnotatedDir annotated = LoadAnnotatedDir(dir);
    const std::unique_ptr<Proposer> proposer_owner = MakeProposer(dir, model_name, annotated);
    Proposer& proposer = *proposer_owner;
    std::vector<std::string> picked;
    try {
      picked = proposer.Suggest(frames, count);
    } catch (const Error& e) {
      throw InputError(e.what());
    }
    if (picked.empty()) {
      std::fprintf(stderr, "aam-annotate suggest: error: every frame given is already annotated in %s\n",
                   dir.c_str());
      return 1;
    }
    for (const std::string& p : picked) std::printf("%s\n", p.c_str());
    return 0;
  });
}

}  // namespace aam::annotate
