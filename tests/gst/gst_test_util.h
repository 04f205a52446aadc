// Helpers shared by the GStreamer tests: GStreamer set-up, the synthetic
// cassette model on disk, frames in any supported format, bus access.
#pragma once

#include <gst/check/gstharness.h>
#include <gst/gst.h>
#include <gst/video/video.h>
#include <gstaammeta.h>

#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "aam/model_builder.h"
#include "aam/shape.h"
#include "json_reader.h"
#include "synthetic.h"

namespace aam::gsttest {

// Every format aamtrack accepts (aamoverlay also takes packed 4:2:2 YUV).
const std::vector<GstVideoFormat>& AllFormats();

// aam::test::CassetteModel() saved once per process; its path.
const std::string& CassetteModelPath();

// The cassette training views as BGR images (grey content), for colour
// models.
TrainingSet ColourCassetteTrainingSet();

// Frame `index` of the default synthetic test sequence (cached).
const synth::SyntheticImage& SequenceFrame(int index);

// A frame of `format` holding `grey` (luma = grey, R = G = B = grey; chroma,
// alpha, x bytes and row padding are noise, so reading them by mistake
// shows). `stride_pad` > 0 adds that many bytes of padding to each
// row (chroma rows proportionally), described by a GstVideoMeta.
// With `neutral`, chroma is 128 and alpha/x 255 instead (for colour models).
GstBuffer* MakeFrame(const cv::Mat& grey, GstVideoFormat format,
                     int stride_pad = 0, bool neutral = false);
std::string CapsFor(GstVideoFormat format, int width, int height);

// The harness has no bus: this gives `element` one (call before the state
// change you want to observe). Returns a new reference.
GstBus* AttachBus(GstElement* element);
// The first error on `bus` as "message | debug", or nullopt.
std::optional<std::string> PopError(GstBus* bus);
// All element messages named `name` currently on `bus` (new references).
std::vector<GstMessage*> PopElementMessages(GstBus* bus, const char* name);

// aamtrack with `model` set, wrapped in a harness (PLAYING) with `caps`.
// The element gets a bus (returned through `bus` when non-null). The
// harness answers latency queries as a `live` upstream (GstHarness's own
// default is live; ours is not, as a file source: search=auto is sync).
GstHarness* TrackHarness(const std::string& model, const std::string& caps,
                         GstBus** bus = nullptr, bool live = false);

// Object i of a meta as a Shape (2 x n, pixels).
Shape PointsOf(const GstAamFitObject& object);
// Points of a structure field holding a flat GstValueArray of doubles.
Shape PointsOf(const GstStructure* s, const char* field = "points");
// Mean landmark distance between two shapes of equal size (pixels).
double MeanDistance(const Shape& a, const Shape& b);

// Runs `command` through /bin/sh; returns its exit status (-1 on a signal).
int RunCommand(const std::string& command);
// `s` in single quotes for /bin/sh.
std::string Quote(const std::string& s);
// The whole file (binary), "" when it cannot be read.
std::string ReadText(const std::string& path);
// The aam-track under test ($AAM_TRACK, set by meson test; "" unset).
std::string AamTrackPath();

// The cassette training views (grey), as aam::test::CassetteModel() uses.
TrainingSet CassetteTrainingSet();

// Video frames `filesrc ! decodebin ! fakesink` gets out of `path` before
// EOS or the first error (a truncated file counts what precedes the cut);
// 0 when nothing plays ("no playable streams").
int DecodedFrames(const std::string& path);
// The first `max_frames` video frames of `path` (decodebin), as BGR.
std::vector<cv::Mat> DecodeBgrFrames(const std::string& path, int max_frames);
// Pixels of `region` (clipped to `bgr`) that are clearly green: G above R
// and B by more than 60 (aamoverlay's default colour; grey has none).
int CountGreenPixels(const cv::Mat& bgr, cv::Rect region);
// Every line of a JSON lines file, parsed. A line that is not valid JSON, or
// a last line without its '\n' (a write cut short), is a test failure
// naming the file and line.
std::vector<Json> ReadJsonLines(const std::string& path);

}  // namespace aam::gsttest
