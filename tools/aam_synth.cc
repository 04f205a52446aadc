// aam-synth: writes the synthetic DAT-cassette data set (the paper's
// section 4 experiment): training views with .asf annotations and a test
// sequence with ground truth.

#include <cmath>
#include <cstdio>
#include <string>

#include "aam/error.h"
#include "synthetic.h"
#include "tool_common.h"

namespace {

constexpr char kUsage[] =
    "usage: aam-synth --out DIR [--seed N] [--frames N] [--views N] [--max-yaw DEG]\n"
    "                 [--noise SD] [--leaves-frame] [--occluder KIND] [--occluded F]\n"
    "                 [--lighting KIND]\n"
    "\n"
    "Renders a planar DAT cassette seen in perspective (QCIF 176x144 greyscale) and\n"
    "writes DIR/train/cassette_NN.{png,asf} (views rotated about the vertical axis,\n"
    "plain background) and DIR/sequence/frame_NNNNN.{png,pts} plus\n"
    "DIR/sequence/groundtruth.csv (moving object over clutter, noise, lighting ramp).\n"
    "\n"
    "  --out DIR        output directory (created)\n"
    "  --seed N         seed of the sequence's motion, clutter and noise (default 1)\n"
    "  --frames N       length of the test sequence (default 300)\n"
    "  --views N        number of training views (default 5)\n"
    "  --max-yaw DEG    training views span [-DEG, +DEG] of yaw (default 30, max 60)\n"
    "  --noise SD       Gaussian noise of the sequence, grey levels (default 4)\n"
    "  --leaves-frame   the object leaves the frame over [0.4, 0.55) of the sequence;\n"
    "                   while it slides out and in, points may lie outside the image\n"
    "  --occluder KIND  none (default), black (a band over the left side), clutter (a\n"
    "                   textured band over the top) or hand (a moving palm and forearm),\n"
    "                   over frames [0.35, 0.65) of the sequence; writes\n"
    "                   DIR/sequence/occlusion.csv (frame,area,o0,...,o11: the hidden\n"
    "                   fraction of the object and 1 per hidden landmark)\n"
    "  --occluded F     fraction of the object's area the occluder hides, in\n"
    "                   [0.05, 0.6] (default 0.3)\n"
    "  --lighting KIND  none (default), shadow (a soft shadow edge sweeping across the\n"
    "                   object) or highlight (a saturating specular highlight), over the\n"
    "                   same frames\n"
    "  --help           show this text\n";

int UsageError(const std::string& message) {
  std::fprintf(stderr, "aam-synth: %s\nTry 'aam-synth --help'.\n", message.c_str());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  aam::synth::CassetteOptions options;
  std::string out_dir;
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string arg = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc) throw aam::Error(arg + " needs a value");
        return argv[++i];
      };
      if (arg == "--help" || arg == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
      } else if (arg == "--out") {
        out_dir = value();
      } else if (arg == "--seed") {
        int seed = aam::tools::ParseInt(arg, value());
        if (seed < 0) throw aam::Error("--seed: must be >= 0, got " + std::to_string(seed));
        options.seed = static_cast<uint32_t>(seed);
      } else if (arg == "--frames") {
        options.frames = aam::tools::ParseInt(arg, value());
      } else if (arg == "--views") {
        options.train_views = aam::tools::ParseInt(arg, value());
      } else if (arg == "--max-yaw") {
        options.max_yaw_degrees = aam::tools::ParseDouble(arg, value());
      } else if (arg == "--noise") {
        options.noise_sd = aam::tools::ParseDouble(arg, value());
      } else if (arg == "--leaves-frame") {
        options.leaves_frame = true;
      } else if (arg == "--occluder") {
        const std::string v = value();
        if (v == "none") options.occluder = aam::synth::Occluder::kNone;
        else if (v == "black") options.occluder = aam::synth::Occluder::kBlack;
        else if (v == "clutter") options.occluder = aam::synth::Occluder::kClutter;
        else if (v == "hand") options.occluder = aam::synth::Occluder::kHand;
        else throw aam::Error("--occluder: expected none, black, clutter or hand, got '" + v + "'");
      } else if (arg == "--occluded") {
        options.occluded_fraction = aam::tools::ParseDouble(arg, value());
        if (!(options.occluded_fraction >= 0.05 && options.occluded_fraction <= 0.6))
          throw aam::Error("--occluded: must be in [0.05, 0.6], got " + std::to_string(options.occluded_fraction));
      } else if (arg == "--lighting") {
        const std::string v = value();
        if (v == "none") options.lighting = aam::synth::Lighting::kNone;
        else if (v == "shadow") options.lighting = aam::synth::Lighting::kShadowEdge;
        else if (v == "highlight") options.lighting = aam::synth::Lighting::kHighlight;
        else throw aam::Error("--lighting: expected none, shadow or highlight, got '" + v + "'");
      } else {
        return UsageError("unknown option '" + arg + "'");
      }
    }
  } catch (const aam::Error& e) {
    return UsageError(e.what());
  }
  if (out_dir.empty()) return UsageError("--out DIR is required");
  if (options.leaves_frame && options.occluder != aam::synth::Occluder::kNone)
    return UsageError("--leaves-frame and --occluder cannot be combined");

  try {
    aam::synth::WriteCassetteDataset(out_dir, options);
  } catch (const aam::Error& e) {
    std::fprintf(stderr, "aam-synth: error: %s\n", e.what());
    return 1;
  }
  std::string extra = options.leaves_frame ? ", object leaves the frame" : "";
  const aam::synth::FrameRange window = aam::synth::DisturbanceWindow(options);
  if (options.occluder != aam::synth::Occluder::kNone)
    extra += std::string(", ") + aam::synth::OccluderName(options.occluder) + " occluder over " +
             std::to_string(static_cast<int>(std::lround(100 * options.occluded_fraction))) + " %";
  if (options.lighting != aam::synth::Lighting::kNone)
    extra += std::string(", ") + aam::synth::LightingName(options.lighting);
  if (window.end > window.begin)
    extra += " in frames " + std::to_string(window.begin) + "-" + std::to_string(window.end - 1);
  std::printf(
      "aam-synth: wrote %d training views (yaw -%g..+%g deg) and %d frames (seed %u, noise %g%s) "
      "to %s\n",
      options.train_views, options.max_yaw_degrees, options.max_yaw_degrees, options.frames,
      options.seed, options.noise_sd, extra.c_str(), out_dir.c_str());
  return 0;
}
