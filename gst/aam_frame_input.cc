#include "aam_frame_input.h"

#include <string>
#include <utility>

#include "aam/error.h"

namespace aam::gst {

bool MappedFrame::Map(const GstVideoInfo* info, GstBuffer* buffer, int flags) {
  mapped_ = gst_video_frame_map(&frame_, const_cast<GstVideoInfo*>(info),
                                buffer, static_cast<GstMapFlags>(flags));
  return mapped_;
}

void MappedFrame::Unmap() {
  if (mapped_) gst_video_frame_unmap(&frame_);
  mapped_ = false;
}

cv::Mat WrapPlane0(GstVideoFrame* frame) {
  const GstVideoFormatInfo* finfo = frame->info.finfo;
  const int pstride = GST_VIDEO_FORMAT_INFO_IS_RGB(finfo)
                          ? GST_VIDEO_FORMAT_INFO_PSTRIDE(finfo, 0)
                          : 1;
  return cv::Mat(GST_VIDEO_FRAME_HEIGHT(frame), GST_VIDEO_FRAME_WIDTH(frame),
                 CV_8UC(pstride), GST_VIDEO_FRAME_PLANE_DATA(frame, 0),
                 static_cast<size_t>(GST_VIDEO_FRAME_PLANE_STRIDE(frame, 0)));
}

FrameInput::FrameInput(FrameInput&& other) noexcept {
  *this = std::move(other);
}

FrameInput& FrameInput::operator=(FrameInput&& other) noexcept {
  if (this != &other) {
    Release();
    channels_ = std::exchange(other.channels_, 0);
    kind_ = other.kind_;
    mix_ = std::move(other.mix_);
    converted_ = std::move(other.converted_);
    converter_ = std::exchange(other.converter_, nullptr);
    converted_info_ = other.converted_info_;
    converted_buffer_ = std::exchange(other.converted_buffer_, nullptr);
  }
  return *this;
}

FrameInput::~FrameInput() { Release(); }

void FrameInput::Release() {
  if (converter_ != nullptr) gst_video_converter_free(converter_);
  converter_ = nullptr;
  gst_clear_buffer(&converted_buffer_);
  converted_.release();
  mix_.release();
  channels_ = 0;
}

FrameInput FrameInput::Plan(const GstVideoInfo& info, int channels) {
  const GstVideoFormatInfo* finfo = info.finfo;
  const int width = GST_VIDEO_INFO_WIDTH(&info);
  const int height = GST_VIDEO_INFO_HEIGHT(&info);

  FrameInput in;
  if (!GST_VIDEO_FORMAT_INFO_IS_RGB(finfo)) {
    // Grey model: the luma plane is the image. A grey frame has no colour to
    // give a colour model either; the pyramid replicates it.
    if (channels == 1 || GST_VIDEO_FORMAT_INFO_IS_GRAY(finfo)) {
      in.kind_ = Kind::kPlane0;
    } else {
      in.kind_ = Kind::kConverter;
      // The converter only changes the format: rate, aspect and interlacing
      // must match the input's.
      gst_video_info_set_interlaced_format(
          &in.converted_info_, GST_VIDEO_FORMAT_BGR,
          GST_VIDEO_INFO_INTERLACE_MODE(&info), width, height);
      GST_VIDEO_INFO_FPS_N(&in.converted_info_) = GST_VIDEO_INFO_FPS_N(&info);
      GST_VIDEO_INFO_FPS_D(&in.converted_info_) = GST_VIDEO_INFO_FPS_D(&info);
      GST_VIDEO_INFO_PAR_N(&in.converted_info_) = GST_VIDEO_INFO_PAR_N(&info);
      GST_VIDEO_INFO_PAR_D(&in.converted_info_) = GST_VIDEO_INFO_PAR_D(&info);
      in.converter_ = gst_video_converter_new(const_cast<GstVideoInfo*>(&info),
                                              &in.converted_info_, nullptr);
      if (in.converter_ == nullptr)
        throw aam::Error(std::string("cannot convert ") +
                         GST_VIDEO_INFO_NAME(&info) + " to BGR");
      in.converted_buffer_ = gst_buffer_new_allocate(
          nullptr, GST_VIDEO_INFO_SIZE(&in.converted_info_), nullptr);
    }
  } else if (channels == 3 &&
             GST_VIDEO_INFO_FORMAT(&info) == GST_VIDEO_FORMAT_BGR) {
    in.kind_ = Kind::kPlane0;
  } else {
    // Luma (grey model) or a byte permutation to BGR (colour model) of each
    // 3- or 4-byte pixel: one cv::transform into a buffer of this plan.
    const int pstride = GST_VIDEO_FORMAT_INFO_PSTRIDE(finfo, 0);
    const int r = GST_VIDEO_FORMAT_INFO_POFFSET(finfo, GST_VIDEO_COMP_R);
    const int g = GST_VIDEO_FORMAT_INFO_POFFSET(finfo, GST_VIDEO_COMP_G);
    const int b = GST_VIDEO_FORMAT_INFO_POFFSET(finfo, GST_VIDEO_COMP_B);
    in.kind_ = Kind::kPackedMix;
    in.mix_ = cv::Mat::zeros(channels, pstride, CV_32F);
    if (channels == 1) {
      in.mix_.at<float>(0, r) = static_cast<float>(kLumaR);
      in.mix_.at<float>(0, g) = static_cast<float>(kLumaG);
      in.mix_.at<float>(0, b) = static_cast<float>(kLumaB);
    } else {
      in.mix_.at<float>(0, b) = 1.0f;
      in.mix_.at<float>(1, g) = 1.0f;
      in.mix_.at<float>(2, r) = 1.0f;
    }
    in.converted_.create(height, width, CV_8UC(channels));
  }
  in.channels_ = channels;
  return in;
}

cv::Mat FrameInput::Image(GstVideoFrame* frame, MappedFrame& scratch) {
  switch (kind_) {
    case Kind::kPlane0:
      return WrapPlane0(frame);
    case Kind::kPackedMix:
      cv::transform(WrapPlane0(frame), converted_, mix_);
      return converted_;
    case Kind::kConverter:
      if (!scratch.Map(&converted_info_, converted_buffer_, GST_MAP_WRITE))
        throw aam::Error("cannot map the conversion buffer");
      gst_video_converter_frame(converter_, frame, scratch.get());
      return WrapPlane0(scratch.get());
  }
  return {};
}

}  // namespace aam::gst
