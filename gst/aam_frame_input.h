// Frame input for aamtrack: how a negotiated video format reaches the
// tracker as a cv::Mat. The plan is chosen once per caps and model (in
// set_info and on model load), never per frame. Internal to the plugin.
#pragma once

#include <gst/video/video.h>

#include <opencv2/core.hpp>

namespace aam::gst {

// BT.601 luma, the weights GStreamer uses for GRAY8: RGB input read by
// aamtrack and its videoconvert'ed GRAY8 give the tracker the same image,
// and the overlay's drawing colour on YUV is the colour's luma.
inline constexpr double kLumaR = 0.299, kLumaG = 0.587, kLumaB = 0.114;

// RAII for gst_video_frame_map(): unmapped on every exit path.
class MappedFrame {
 public:
  MappedFrame() = default;
  MappedFrame(const MappedFrame&) = delete;
  MappedFrame& operator=(const MappedFrame&) = delete;
  ~MappedFrame() { Unmap(); }
  // Maps `buffer` as `info` (flags: GstMapFlags | GstVideoFrameFlags);
  // false when it cannot be mapped. Precondition: not mapped.
  bool Map(const GstVideoInfo* info, GstBuffer* buffer, int flags);
  void Unmap();
  GstVideoFrame* get() { return &frame_; }

 private:
  GstVideoFrame frame_{};
  bool mapped_ = false;
};

// The frame's plane 0 as a cv::Mat header over the mapped memory (no copy),
// with the real stride: CV_8UC1 for grey/YUV, CV_8UC(pixel stride) for packed.
cv::Mat WrapPlane0(GstVideoFrame* frame);

// How frames of one format reach a model with 1 (grey) or 3 (BGR) channels:
//  - grey and YUV for a grey model, BGR for a colour model: plane 0 as is;
//  - packed RGB family: per-pixel weighted bytes (luma or a permutation to
//    BGR) with one cv::transform into a buffer of this plan;
//  - YUV for a colour model: a GstVideoConverter to BGR.
// Not thread-safe: one plan per stream, used by the streaming thread.
class FrameInput {
 public:
  FrameInput() = default;
  FrameInput(const FrameInput&) = delete;
  FrameInput& operator=(const FrameInput&) = delete;
  FrameInput(FrameInput&& other) noexcept;
  FrameInput& operator=(FrameInput&& other) noexcept;
  ~FrameInput();

  // The plan for frames of `info` and a model with `channels` channels; its
  // buffers are allocated here, once. Throws aam::Error when the format
  // cannot be converted.
  static FrameInput Plan(const GstVideoInfo& info, int channels);

  // True once planned (an empty FrameInput has no plan).
  bool planned() const { return channels_ != 0; }

  // The tracker's image of `frame` (mapped as the planned info). The result
  // may point into `frame`, into this plan's buffer or into `scratch`,
  // which holds the converted frame's mapping; it is valid while all three
  // are. Throws aam::Error when the conversion buffer cannot be mapped.
  // Precondition: planned().
  cv::Mat Image(GstVideoFrame* frame, MappedFrame& scratch);

 private:
  enum class Kind { kPlane0, kPackedMix, kConverter };
  void Release();

  int channels_ = 0;
  Kind kind_ = Kind::kPlane0;
  cv::Mat mix_;        // kPackedMix: CV_32F, channels x bytes-per-pixel
  cv::Mat converted_;  // kPackedMix: the converted frame
  GstVideoConverter* converter_ = nullptr;  // kConverter
  GstVideoInfo converted_info_{};
  GstBuffer* converted_buffer_ = nullptr;
};

}  // namespace aam::gst
