// aam-annotate: landmark annotation for one's own images or video.
//   aam-annotate [serve] FOLDER|VIDEO|URI [options]   the web application
//   aam-annotate propose ...                          a proposal, headless
//   aam-annotate suggest ...                          the frames to annotate next
#include <gst/gst.h>

#include <cstdio>
#include <cstring>
#include <string>

#include "aam/error.h"
#include "headless.h"
#include "server.h"
#include "tool_common.h"

namespace {

using aam::tools::ArgList;
using aam::tools::UsageError;

void PrintHelp() {
  std::printf("%s\n%s\n%s", aam::annotate::kServeUsage, aam::annotate::kProposeUsage, aam::annotate::kSuggestUsage);
}

int RunServe(int argc, char** argv) {
  aam::annotate::ServerOptions options;
  for (ArgList args(argc, argv); args.Next();) {
    if (args.Is("--help") || args.Is("-h")) {
      PrintHelp();
      return 0;
    } else if (args.Is("--model")) {
      options.model = args.Value();
    } else if (args.Is("--template")) {
      options.template_path = args.Value();
    } else if (args.Is("--port")) {
      options.port = aam::tools::ParseInt("--port", args.Value(), 0, 65535);
    } else if (args.Is("--every")) {
      options.selection.every = aam::tools::ParseInt("--every", args.Value(), 1, 1000000);
      options.selection_given = true;
    } else if (args.Is("--frames")) {
      for (int f : aam::tools::ParseIndexList("--frames", args.Value())) options.selection.picked.insert(f);
      options.selection_given = true;
    } else if (args.Is("--frames-dir")) {
      options.frames_folder = args.Value();
    } else if (args.Is("--max-body")) {
      options.max_body_bytes = static_cast<size_t>(aam::tools::ParseInt("--max-body", args.Value(), 1024, 1 << 30));
    } else if (args.Is("--")) {
      if (!args.Next()) throw UsageError("expected a folder, video or URI after --");
      if (!options.input.empty()) throw UsageError("one input only, got '" + options.input + "' and '" + args.arg() + "'");
      options.input = args.arg();
    } else if (args.IsOption()) {
      throw UsageError("unknown option " + args.arg());
    } else {
      if (!options.input.empty()) throw UsageError("one input only, got '" + options.input + "' and '" + args.arg() + "'");
      options.input = args.arg();
    }
  }
  if (options.input.empty()) throw UsageError("expected a folder of images, a video file or a URI");
  if (options.selection.every > 0 && !options.selection.picked.empty())
    throw UsageError("--every and --frames exclude each other");
  gst_init(nullptr, nullptr);
  return aam::annotate::Serve(options);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 2 && std::strcmp(argv[1], "propose") == 0) return aam::annotate::RunPropose(argc - 1, argv + 1);
  if (argc >= 2 && std::strcmp(argv[1], "suggest") == 0) return aam::annotate::RunSuggest(argc - 1, argv + 1);
  if (argc >= 2 && std::strcmp(argv[1], "serve") == 0)
    return aam::tools::RunMain("aam-annotate", RunServe, argc - 1, argv + 1);
  return aam::tools::RunMain("aam-annotate", RunServe, argc, argv);
}
