// A small strict JSON reader (RFC 8259 grammar) for the tests that check
// aam-track's JSON lines: enough to prove each line is valid JSON and to read
// the fields back.
#pragma once

#include <cctype>
#include <map>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

#include "aam/shape.h"

namespace aam::gsttest {

struct Json {
  std::variant<std::nullptr_t, bool, double, std::string, std::vector<Json>,
               std::map<std::string, Json>>
      v;
  bool is_null() const { return std::holds_alternative<std::nullptr_t>(v); }
  double num() const { return std::get<double>(v); }
  const std::string& str() const { return std::get<std::string>(v); }
  const std::vector<Json>& arr() const {
    return std::get<std::vector<Json>>(v);
  }
  const std::map<std::string, Json>& obj() const {
    return std::get<std::map<std::string, Json>>(v);
  }
  const Json& at(const std::string& key) const { return obj().at(key); }
  bool has(const std::string& key) const { return obj().count(key) > 0; }
};

class JsonParser {
 public:
  explicit JsonParser(const std::string& text) : s_(text) {}
  // Throws std::runtime_error naming the offset of the first error.
  Json Document() {
    Json j = Value();
    Space();
    if (i_ != s_.size()) Fail("trailing characters");
    return j;
  }

 private:
  [[noreturn]] void Fail(const std::string& why) {
    throw std::runtime_error(why + " at offset " + std::to_string(i_));
  }
  void Space() {
    while (i_ < s_.size() && std::strchr(" \t\r\n", s_[i_]) != nullptr) i_++;
  }
  bool Eat(char c) {
    Space();
    if (i_ < s_.size() && s_[i_] == c) return ++i_, true;
    return false;
  }
  void Expect(char c) {
    if (!Eat(c)) Fail(std::string("expected '") + c + "'");
  }
  bool Word(const char* w) {
    const size_t n = std::strlen(w);
    if (s_.compare(i_, n, w) != 0) return false;
    i_ += n;
    return true;
  }
  void Digits() {
    const size_t d = i_;
    while (i_ < s_.size() && std::isdigit(static_cast<unsigned char>(s_[i_])))
      i_++;
    if (i_ == d) Fail("expected a digit");
  }
  std::string String() {
    Expect('"');
    std::string out;
    while (i_ < s_.size() && s_[i_] != '"') {
      if (static_cast<unsigned char>(s_[i_]) < 0x20) Fail("control character");
      if (s_[i_] == '\\' &&
          (++i_ >= s_.size() || std::strchr("\"\\/bfnrtu", s_[i_]) == nullptr))
        Fail("bad escape");
      out += s_[i_++];
    }
    if (i_ >= s_.size()) Fail("unterminated string");
    i_++;
    return out;
  }
  Json Value() {
    Space();
    if (i_ >= s_.size()) Fail("unexpected end");
    const char c = s_[i_];
    if (c == '{') {
      i_++;
      std::map<std::string, Json> obj;
      if (!Eat('}')) {
        do {
          Space();
          std::string key = String();
          Expect(':');
          obj[key] = Value();
        } while (Eat(','));
        Expect('}');
      }
      return {obj};
    }
    if (c == '[') {
      i_++;
      std::vector<Json> arr;
      if (!Eat(']')) {
        do arr.push_back(Value());
        while (Eat(','));
        Expect(']');
      }
      return {arr};
    }
    if (c == '"') return {String()};
    if (Word("null")) return {nullptr};
    if (Word("true")) return {true};
    if (Word("false")) return {false};
    if (c != '-' && !std::isdigit(static_cast<unsigned char>(c)))
      Fail("unexpected character");
    const size_t start = i_;
    if (s_[i_] == '-') i_++;
    if (i_ < s_.size() && s_[i_] == '0')
      i_++;
    else
      Digits();
    if (i_ < s_.size() && s_[i_] == '.') {
      i_++;
      Digits();
    }
    if (i_ < s_.size() && (s_[i_] == 'e' || s_[i_] == 'E')) {
      i_++;
      if (i_ < s_.size() && (s_[i_] == '+' || s_[i_] == '-')) i_++;
      Digits();
    }
    return {std::stod(s_.substr(start, i_ - start))};
  }

  const std::string& s_;
  size_t i_ = 0;
};

// An aam-track object's "points" ([[x, y], ...]) as a 2 x n shape.
inline Shape PointsOf(const Json& object) {
  const std::vector<Json>& pts = object.at("points").arr();
  Shape s(2, static_cast<Eigen::Index>(pts.size()));
  for (size_t k = 0; k < pts.size(); k++) {
    s(0, static_cast<Eigen::Index>(k)) = pts[k].arr()[0].num();
    s(1, static_cast<Eigen::Index>(k)) = pts[k].arr()[1].num();
  }
  return s;
}

}  // namespace aam::gsttest
