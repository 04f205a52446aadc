// aam-annotate's headless subcommands alone (propose, suggest), for the
// tests and the annotation-effort benchmark; not installed.
#include <cstdio>
#include <cstring>

#include "headless.h"

int main(int argc, char** argv) {
  if (argc >= 2 && std::strcmp(argv[1], "propose") == 0)
    return aam::annotate::RunPropose(argc - 1, argv + 1);
  if (argc >= 2 && std::strcmp(argv[1], "suggest") == 0)
    return aam::annotate::RunSuggest(argc - 1, argv + 1);
  if (argc >= 2 && (std::strcmp(argv[1], "--help") == 0 || std::strcmp(argv[1], "-h") == 0)) {
    std::printf("%s\n%s", aam::annotate::kProposeUsage, aam::annotate::kSuggestUsage);
    return 0;
  }
  std::fprintf(stderr, "aam-annotate-headless: error: expected a subcommand, propose or suggest\n%s\n%s",
               aam::annotate::kProposeUsage, aam::annotate::kSuggestUsage);
  return 2;
}
