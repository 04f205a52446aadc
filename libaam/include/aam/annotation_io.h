// Landmark annotation files: AAM-API .asf and ibug .pts.
//
// Both readers take UTF-8 (or ASCII) text with an optional byte-order mark
// and LF, CRLF or CR-only line endings; UTF-16 is refused, naming it.
#pragma once

#include <string>
#include <vector>

#include "aam/shape.h"

namespace aam {

// .asf point type flags (AAM-API, imm_face_db.pdf).
enum PointFlag : int {
  kPointInner = 0x1,       // not on the outer contour
  kPointArtificial = 0x2,  // placed by hand between real landmarks
  kPointOpenPath = 0x4,    // belongs to an open path
  kPointHole = 0x8,        // belongs to a closed path that is a hole
};

// Per-landmark connectivity from an .asf file.
struct LandmarkInfo {
  int path = 0;
  int flags = 0;
  int connects_from = 0;
  int connects_to = 0;
};

// One annotated image: landmarks in image pixels.
struct Annotation {
  Shape points;                         // 2 x n, pixels
  std::vector<LandmarkInfo> topology;   // empty for .pts
  std::string image_file;               // host image named by the .asf, or ""
};

// Reads an AAM-API .asf file; relative coordinates are multiplied by the
// image size. Throws aam::Error naming file and line for a malformed file
// (bad counts, non-numbers, point indices out of order, connectivity out of
// range, coordinates outside [0, 1]).
Annotation ReadAsf(const std::string& path, int image_width, int image_height);

// Writes an .asf with coordinates relative to the image size (17 significant
// digits, so ReadAsf(WriteAsf(a)) reproduces a exactly up to rounding of
// the division). An empty topology is written as one closed path.
void WriteAsf(const std::string& path, const Annotation& annotation,
              int image_width, int image_height);

// Reads an ibug .pts file (pixels). When image_width/height are > 0 points
// outside the image are rejected. Throws aam::Error naming file and line.
Annotation ReadPts(const std::string& path, int image_width = 0,
                   int image_height = 0);

// Writes an ibug .pts file with 17 significant digits.
void WritePts(const std::string& path, const Shape& points);

// Reads an .asf or .pts by extension; throws for any other extension.
Annotation ReadAnnotation(const std::string& path, int image_width,
                          int image_height);

}  // namespace aam
