// aam-annotate's proposals: where the landmarks of an image not annotated
// yet probably are, from the images already annotated (Lucas-Kanade flow
// from the nearest annotated frame, an interim AAM rebuilt from them) and an
// optional seed model; and which frames to annotate next. Shared by the
// headless subcommands (propose, suggest) and the web server. Internal to
// the tools.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "aam/model.h"
#include "aam/shape.h"

namespace aam::annotate {

// One annotated image: its path and its landmarks in pixels.
struct Annotated {
  std::string image;
  Shape shape;
};

// Where a proposal came from, best first.
enum class ProposalSource {
  kFlow,          // pyramidal LK flow from the nearest annotated frame
  kInterimModel,  // the interim AAM, fitted near the flow proposal or found by a search
  kSeedModel,     // the seed model given on the command line
  kMeanShape,     // nothing better: the mean of the annotated shapes (or none)
};
const char* ProposalSourceName(ProposalSource s);

struct Proposal {
  Shape shape;  // in the image's pixels; empty when nothing can be proposed
  ProposalSource source = ProposalSource::kMeanShape;
  double fit_error = 0;  // the model's texture error when a model fitted it, else 0
};

// Thread safety: Update() and Propose()/Suggest() may run concurrently
// (Update builds the new interim model aside and swaps it in).
class Proposer {
 public:
  // `seed`: a model whose points match the annotations (e.g. models/face.aam
  // for 58-point IMM faces), or none.
  explicit Proposer(std::optional<Model> seed = std::nullopt);
  ~Proposer();
  Proposer(const Proposer&) = delete;
  Proposer& operator=(const Proposer&) = delete;

  // The images annotated so far; rebuilds the interim model when there are
  // two or more (slow: seconds; call it off a request thread).
  void Update(const std::vector<Annotated>& annotated);

  // The proposal for the image at `image` (a path readable by
  // aam::ReadImage). Throws aam::Error for an unreadable image.
  Proposal Propose(const std::string& image) const;
  // The proposal of one source alone (an empty shape when that source has
  // none for this image, e.g. kInterimModel before two annotations), to
  // compare sources. Throws aam::Error for an unreadable image.
  Proposal ProposeFrom(const std::string& image, ProposalSource source) const;

  // The `count` frames of `frames` to annotate next (those the current
  // model fits worst, or whose fitted shapes are farthest from the
  // annotated ones), most useful first; never one already annotated.
  std::vector<std::string> Suggest(const std::vector<std::string>& frames, int count) const;

  // The interim model of the last Update() (shape and combined variance
  // 0.99, texture 0.98: a model of a few images keeps nearly all their
  // variation), or none before two annotations or when they could not make
  // one.
  std::optional<Model> interim_model() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace aam::annotate
