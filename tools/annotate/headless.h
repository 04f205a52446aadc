// aam-annotate's headless subcommands, for scripts, tests and benchmarks:
//   propose --annotated DIR [--model SEED.aam] --out NEW.pts NEW_IMAGE
//   suggest --annotated DIR [--model SEED.aam] [--count K] FRAME...
// Each takes its subcommand's argv (argv[0] is the subcommand name), prints
// its errors to stderr and returns the exit status: 0 ok, 2 usage error
// (including bad input files and directories named on the command line),
// 1 failure (nothing could be proposed, a file could not be written).
#pragma once

namespace aam::annotate {

extern const char* const kProposeUsage;
extern const char* const kSuggestUsage;

int RunPropose(int argc, char** argv);
int RunSuggest(int argc, char** argv);

}  // namespace aam::annotate
