// aam-info: prints the summary of a model file.

#include <cstdio>
#include <string>

#include "aam/error.h"
#include "aam/model.h"
#include "tool_common.h"

namespace {

constexpr char kTool[] = "aam-info";
constexpr char kUsage[] =
    "usage: aam-info MODEL\n"
    "\n"
    "MODEL is a model file or a shipped model's short name (face; see models/README.md).\n"
    "\n"
    "Prints what a model file holds: points, triangles, training samples, channels,\n"
    "predictor, Ws and the mean object size; the shape modes with the variance each\n"
    "explains; and per pyramid level the reference frame, texture and combined modes,\n"
    "the fit-error threshold and the convergence ranges measured at build time\n"
    "(translation in % of the object's RMS radius, scale in %, rotation in degrees).\n"
    "\n"
    "  --help   show this text\n";

int Run(int argc, char** argv) {
  std::string path;
  for (aam::tools::ArgList args(argc, argv); args.Next();) {
    if (args.Is("--help") || args.Is("-h")) {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (args.IsOption()) {
      throw aam::tools::UsageError("unknown option '" + args.arg() + "'");
    } else if (!path.empty()) {
      throw aam::tools::UsageError("expected one MODEL, got '" + path + "' and '" + args.arg() + "'");
    } else {
      path = args.arg();
    }
  }
  if (path.empty()) throw aam::tools::UsageError("no MODEL given");
  const std::string file = aam::ResolveModelPath(path);
  const aam::Model model = aam::Model::Load(file);
  std::printf("%s\n", file.c_str());
  aam::tools::PrintModelSummary(stdout, model.Summary());
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return aam::tools::RunMain(kTool, Run, argc, argv); }
